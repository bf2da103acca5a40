"""The import graph of peg_envs, read statically from the source (every import statement, function-level ones
included; imports under ``if TYPE_CHECKING:`` are not run and do not count): no cycle, and nothing under
peg_envs/robots imports an env module, directly or through another module."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent / "peg_envs"
#: the modules that make or drive an env; robots/ must work without them (a robot-side server has no env)
ENV_MODULES = {f"peg_envs.{name}" for name in ("peg_in_hole", "env_base", "real", "velocity", "wrappers", "task",
                                               "actions")}


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(path): path for path in sorted(ROOT.rglob("*.py"))}


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST, module: str) -> set[str]:
    """The peg_envs modules ``module``'s source imports (``from a import b`` imports ``a.b`` where that is a module)."""
    found: set[str] = set()
    package = module if MODULES[module].name == "__init__.py" else module.rpartition(".")[0]

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return {name for name in found if name in MODULES and name != module}


GRAPH = {module: _imports(ast.parse(path.read_text(), str(path)), module) for module, path in MODULES.items()}


def _reachable(start: str) -> set[str]:
    seen: set[str] = set()
    todo = [start]
    while todo:
        for nxt in GRAPH[todo.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


def test_the_graph_was_read():
    assert "peg_envs.robots.server_cli" in GRAPH and "peg_envs.robots.server" in GRAPH["peg_envs.robots.server_cli"]
    # a function-level import counts
    assert "peg_envs.robots.mujoco_robot" in GRAPH["peg_envs.robots.twin"]
    # an import under TYPE_CHECKING does not
    assert "peg_envs.geometry" not in GRAPH["peg_envs.config"]


def test_no_import_cycle():
    cycles = sorted(module for module in GRAPH if module in _reachable(module))
    assert cycles == [], f"modules on an import cycle: {cycles}"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m.startswith("peg_envs.robots")))
def test_robots_never_import_an_env_module(module):
    assert not (_reachable(module) | {module}) & ENV_MODULES
