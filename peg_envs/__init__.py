"""MuJoCo peg-in-hole environments driven by insertion primitives (Zhang et al.), and their robot interface.

Importing this package registers the Gymnasium ids below; it imports neither mujoco nor any RL library.
Per task ``Peg<Task>-v0`` (the hybrid primitives), ``Peg<Task>Discrete-v0`` (the discrete-primitive
baseline, :mod:`peg_envs.wrappers`) and ``Peg<Task>Velocity-v0`` (the continuous velocity-control baseline,
:mod:`peg_envs.velocity`).
"""

from typing import Any

from gymnasium.envs.registration import register

_SIM = "peg_envs.peg_in_hole:PegInHoleEnv"
_DISCRETE = "peg_envs.wrappers:make_discrete_env"
_VELOCITY = "peg_envs.velocity:PegVelocityEnv"

_TASKS: dict[str, dict[str, Any]] = {
    "Square": {"shape": "square"},
    "Triangle": {"shape": "triangle"},
    "Pentagon": {"shape": "pentagon"},
    # the paper's "tighter square" on which primitives for the tight round peg and connectors are learned
    "SquareTight": {"shape": "square", "clearance": 0.4e-3},
    "Round": {"shape": "round"},
    # the paper's real-robot tasks (docs/envs/connectors.md)
    "RoundTight": {"shape": "round_tight"},
    "Waterproof": {"shape": "waterproof"},
    "Ethernet": {"shape": "ethernet"},
}
for _name, _kwargs in _TASKS.items():
    register(id=f"Peg{_name}-v0", entry_point=_SIM, kwargs=_kwargs)
    register(id=f"Peg{_name}Discrete-v0", entry_point=_DISCRETE, kwargs=_kwargs)
    register(id=f"Peg{_name}Velocity-v0", entry_point=_VELOCITY, kwargs=_kwargs)
register(id="PegReal-v0", entry_point="peg_envs.real:PegRealEnv")

SIM_ENV_IDS = tuple(f"Peg{name}-v0" for name in _TASKS)
DISCRETE_ENV_IDS = tuple(f"Peg{name}Discrete-v0" for name in _TASKS)
VELOCITY_ENV_IDS = tuple(f"Peg{name}Velocity-v0" for name in _TASKS)


def __getattr__(name: str) -> Any:
    """``__version__``: the version of the distribution ``sb3-hybrid`` that ships this package (as
    ``sb3_hybrid.__version__``; pyproject.toml is the one place it is written). Read on first access, so that
    importing this package does not import :mod:`importlib.metadata`, which is slow to import."""
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("sb3-hybrid")
        except PackageNotFoundError:  # the source tree on sys.path without an install
            value = "0+unknown"
        globals()["__version__"] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
