"""Static checks of the sb3_hybrid sources: private torch names only in fastpath.py, no import cycle."""

from __future__ import annotations

import ast
from pathlib import Path

import torch as th
from torch.optim import optimizer as torch_optimizer

import sb3_hybrid

PACKAGE = Path(sb3_hybrid.__file__).parent
FASTPATH = PACKAGE / "common" / "fastpath.py"


def _modules() -> dict[str, Path]:
    modules = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


def _private_torch_attributes() -> set[str]:
    """The single-underscore names of torch's modules, tensors, modules and optimizers (dunder names excluded)."""
    objects = [th, th.nn, th.nn.Module, th.nn.Module(), th.Tensor, th.optim.Optimizer, th.optim.Adam, torch_optimizer]
    objects.append(th.optim.Adam([th.nn.Parameter(th.zeros(1))]))
    return {name for obj in objects for name in [*dir(obj), *vars(obj)] if name.startswith("_") and not name.startswith("__")}


def _private_torch_uses(tree: ast.AST, private: set[str]) -> list[str]:
    uses = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr in private:
            uses.append(f"line {node.lineno}: .{node.attr}")
        elif isinstance(node, ast.FunctionDef) and node.name in private:
            uses.append(f"line {node.lineno}: def {node.name}")  # overriding a torch internal
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("torch"):
            for alias in node.names:
                names = [alias.name, *(node.module or "").split(".")]
                if any(name.startswith("_") and not name.startswith("__") for name in names):
                    uses.append(f"line {node.lineno}: from {node.module} import {alias.name}")
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("torch") and any(part.startswith("_") for part in alias.name.split(".")):
                    uses.append(f"line {node.lineno}: import {alias.name}")
    return uses


def test_private_torch_names_appear_only_in_fastpath():
    private = _private_torch_attributes()
    assert {"_fused_adam_", "_modules", "_parameters", "_forward_hooks", "_optimizer_step_pre_hooks"} <= private
    found = {}
    for name, path in _modules().items():
        if path == FASTPATH:
            continue
        uses = _private_torch_uses(ast.parse(path.read_text(), str(path)), private)
        if uses:
            found[name] = uses
    assert not found, f"private torch names outside sb3_hybrid/common/fastpath.py: {found}"
    # and the scan does see them where they are
    assert _private_torch_uses(ast.parse(FASTPATH.read_text()), private)


def _imports(module: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The sb3_hybrid modules that ``module`` imports anywhere (module level, in functions, under TYPE_CHECKING)."""
    is_package = path.name == "__init__.py"
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_package else 0)]
                prefix = ".".join([*base, node.module] if node.module else base)
            else:
                prefix = node.module or ""
            # ``from package import name``: the submodule ``name`` where there is one, else the package itself
            targets = [f"{prefix}.{alias.name}" if f"{prefix}.{alias.name}" in modules else prefix for alias in node.names]
        else:
            continue
        found.update(target for target in targets if target in modules and target != module)
    return found


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for child in sorted(graph[node]):
            if state.get(child) == 1:
                return [*path[path.index(child) :], child]
            if child not in state and (cycle := visit(child)):
                return cycle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_no_import_cycle_in_sb3_hybrid():
    modules = _modules()
    graph = {name: _imports(name, path, modules) for name, path in modules.items()}
    assert {"sb3_hybrid.tsmpdqn", "sb3_hybrid.tsmpdqn.fine_tuning"} <= graph["sb3_hybrid.transfer"]  # the scan sees imports
    # transfer is built on the algorithms, which never import it
    assert not [name for name, imported in graph.items() if "sb3_hybrid.transfer" in imported and name != "sb3_hybrid"]
    assert _cycle(graph) is None, f"import cycle: {' -> '.join(_cycle(graph) or [])}"


def test_the_import_scan_sees_function_level_and_relative_imports(tmp_path):
    source = tmp_path / "module.py"
    source.write_text("def f():\n    from .b import c\n    import pkg.d\n")
    modules = {"pkg.a": source, "pkg.b": source, "pkg.b.c": source, "pkg.d": source}
    assert _imports("pkg.a", source, modules) == {"pkg.b.c", "pkg.d"}


def test_the_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None
