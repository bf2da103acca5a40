"""Start-up hook that registers sb3-hybrid with RL Zoo the moment RL Zoo is imported, and not before.

RL Zoo checks ``--algo`` against ``rl_zoo3.utils.ALGOS`` before it imports ``--gym-packages`` and has no
plugin entry point, so the registration has to happen while RL Zoo's own modules are being imported.
The wheel installs this file as the top-level module ``_sb3_hybrid_zoo_hook`` and two start-up files beside
it in site-packages: ``_sb3_hybrid_zoo.pth``, whose ``import`` line calls :func:`install` on Python 3.14 and
older, and ``_sb3_hybrid_zoo.start`` (PEP 829), whose entry point ``_sb3_hybrid_zoo_hook:install`` Python
3.15 and newer call instead (a matching ``.start`` file disables the ``.pth`` file's ``import`` lines, which
later Pythons ignore altogether). :func:`install` is idempotent, so it does no harm when both run.
It only puts a finder on ``sys.meta_path``: it imports neither torch,
Stable-Baselines3, RL Zoo nor ``sb3_hybrid`` (whose ``__init__`` imports torch), and it does not import
``importlib.abc`` or ``importlib.util`` (what a start-up file costs every Python process matters).

When one of the watched RL Zoo modules has been executed, the matching function of
:mod:`sb3_hybrid.zoo` receives the module. Set ``SB3_HYBRID_NO_ZOO_HOOK=1`` to turn the hook off.
"""

import os
import sys

#: RL Zoo module -> name of the :mod:`sb3_hybrid.zoo` function that receives it once it is executed
WATCHED_MODULES = {
    "rl_zoo3.utils": "register_algorithms",
    "rl_zoo3.hyperparams_opt": "register_samplers",
    "rl_zoo3.exp_manager": "patch_experiment_manager",
}


class ZooRegistrationFinder:
    """Meta path finder that lets the normal finders locate a watched module and wraps its loader."""

    @classmethod
    def find_spec(cls, fullname, path=None, target=None):
        if fullname not in WATCHED_MODULES:
            return None
        for finder in sys.meta_path:
            if finder is cls or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(fullname, path, target)
            if spec is not None:
                break
        else:
            return None
        loader = spec.loader
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        exec_module = loader.exec_module

        def exec_then_register(module):
            exec_module(module)
            import sb3_hybrid.zoo

            getattr(sb3_hybrid.zoo, WATCHED_MODULES[fullname])(module)

        # The loader instance belongs to this spec alone, so wrapping it touches no other import.
        loader.exec_module = exec_then_register
        return spec


def install() -> None:
    """Put the finder first on ``sys.meta_path`` (once, however often it is called), unless
    ``SB3_HYBRID_NO_ZOO_HOOK`` is set. The entry point of the start-up files; takes no arguments (PEP 829)."""
    if os.environ.get("SB3_HYBRID_NO_ZOO_HOOK"):
        return
    # Compared by name: the same file may also be imported as ``sb3_hybrid._zoo_hook`` (another class object).
    if not any(getattr(finder, "__name__", None) == ZooRegistrationFinder.__name__ for finder in sys.meta_path):
        sys.meta_path.insert(0, ZooRegistrationFinder)
