"""The layering, checked on the source tree: every import of ``offboard`` and ``sim_bridge`` (those inside functions
included, only ``if TYPE_CHECKING:`` blocks excepted) runs down the floors of docs/architecture.md, never in a
cycle, and no module reaches for another module's private names.

Floors, lowest first (a module may import its own floor and those below; two sides of one floor never import each
other):

    base      _jit, errors, mat3, configtools
    link|px4  the MAVLink transport and codec | PX4's parameters and mode numbers
    model     frames, missions, dynamics, references
    control   the law, its networks and config, the adapters, the baselines, the controllers by name
    service|sim_bridge   the offboard service | the emulator
    flights   the offline flight, the replication loop, SITL over the link, scenarios, the linear analysis,
              the figures of a run
    apps      demo, replicate, plots, tune, check, faults, warm-up
    cli       the command lines (they dispatch to apps)
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("offboard", "sim_bridge")

# (module or package prefix, floor, side); the longest prefix decides.
FLOORS: tuple[tuple[str, int, str], ...] = (
    ("offboard", 0, ""), ("offboard._jit", 0, ""), ("offboard.errors", 0, ""), ("offboard.mat3", 0, ""),
    ("offboard.configtools", 0, ""),
    ("offboard.link", 1, "link"), ("offboard.px4", 1, "px4"),
    ("offboard.frames", 2, ""), ("offboard.missions", 2, ""), ("offboard.dynamics", 2, ""),
    ("offboard.references", 2, ""), ("offboard.trajectory_table", 2, ""),
    ("offboard.control", 3, ""), ("offboard.baselines", 3, ""), ("offboard.adapters", 3, ""),
    ("offboard.config", 3, ""),
    ("offboard.service", 4, "service"), ("sim_bridge", 4, "sim_bridge"),
    ("offboard.evaluation", 5, ""), ("offboard.simulation", 5, ""), ("offboard.analysis", 5, ""),
    ("offboard.baselines.tuning", 5, ""), ("offboard.vehicles", 5, ""),
    ("offboard.plots", 5, ""),
    ("offboard.service.demo", 6, ""), ("offboard.replicate", 6, ""),
    ("offboard.tune", 6, ""), ("offboard.check", 6, ""), ("offboard.faults", 6, ""), ("offboard.warm", 6, ""),
    ("offboard.cli", 7, ""), ("offboard.service.cli", 7, ""), ("offboard.evaluation.cli", 7, ""),
    ("sim_bridge.cli", 7, ""),
)
APPS = 6
# Private names that belong to the standard library's public API (namedtuple's, argparse's subparsers type).
STDLIB_PRIVATE = {"_replace", "_fields", "_asdict", "_make", "_SubParsersAction"}


@dataclass(frozen=True)
class Import:
    module: str
    target: str
    line: int


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _is_type_checking(node: ast.If) -> bool:
    return "TYPE_CHECKING" in ast.unparse(node.test)


def _statements(node: ast.AST) -> list[ast.stmt]:
    """Every statement under ``node`` that runs at some time: ``if TYPE_CHECKING:`` bodies left out."""
    out: list[ast.stmt] = []
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.If) and _is_type_checking(child):
            for stmt in child.orelse:
                out.append(stmt)
                out.extend(_statements(stmt))
            continue
        if isinstance(child, ast.stmt):
            out.append(child)
        out.extend(_statements(child))
    return out


def _owner(name: str) -> str | None:
    """The project module a dotted import name lands in (the longest prefix that is a module)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(module: str, path: Path) -> list[Import]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: list[Import] = []
    for stmt in _statements(tree):
        names: list[str] = []
        if isinstance(stmt, ast.Import):
            names = [alias.name for alias in stmt.names]
        elif isinstance(stmt, ast.ImportFrom):
            base = stmt.module or ""
            if stmt.level:
                parent = package.split(".")[: len(package.split(".")) - (stmt.level - 1)]
                base = ".".join(parent + ([stmt.module] if stmt.module else []))
            names = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base for alias in stmt.names]
        for name in names:
            target = _owner(name)
            if target is not None and target != module:
                found.append(Import(module, target, stmt.lineno))
    return found


GRAPH = {module: _imports(module, path) for module, path in MODULES.items()}


def floor_of(module: str) -> tuple[int, str]:
    best = max((prefix for prefix, _, _ in FLOORS if module == prefix or module.startswith(prefix + ".")), key=len)
    return next((floor, side) for prefix, floor, side in FLOORS if prefix == best)


def _cycles() -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for edge in GRAPH[v]:
            w = edge.target
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in GRAPH:
        if v not in index:
            visit(v)
    return found


def test_the_walk_sees_imports_inside_functions_and_skips_type_checking_blocks() -> None:
    tree = ast.parse("import a\nif TYPE_CHECKING:\n    import b\nelse:\n    import c\n"
                     "def f():\n    import d\n    if x:\n        from e import g\n")
    imported = [ast.unparse(s) for s in _statements(tree) if isinstance(s, ast.Import | ast.ImportFrom)]
    assert imported == ["import a", "import c", "import d", "from e import g"]


def test_every_module_has_a_floor() -> None:
    for module in MODULES:
        assert any(module == p or module.startswith(p + ".") for p, _, _ in FLOORS), module


def test_there_is_no_import_cycle() -> None:
    assert _cycles() == []


def test_every_import_runs_down_the_floors() -> None:
    upward = []
    for edges in GRAPH.values():
        for edge in edges:
            (src, src_side), (dst, dst_side) = floor_of(edge.module), floor_of(edge.target)
            if dst > src or (dst == src and src_side != dst_side and src_side and dst_side):
                upward.append(f"{edge.module}:{edge.line} -> {edge.target}")
    assert upward == []


def test_no_app_imports_another_app() -> None:
    """Apps share what they have in common through the floors below; only the command lines import apps."""
    crossing = [f"{e.module}:{e.line} -> {e.target}" for edges in GRAPH.values() for e in edges
                if floor_of(e.module)[0] == APPS and floor_of(e.target)[0] == APPS]
    assert crossing == []


def test_the_emulator_imports_neither_the_controllers_nor_the_service() -> None:
    for module, edges in GRAPH.items():
        if module.startswith("sim_bridge"):
            for edge in edges:
                assert not any(edge.target == p or edge.target.startswith(p + ".") for p in (
                    "offboard.control", "offboard.baselines", "offboard.service", "offboard.config",
                    "offboard.adapters")), edge


def _private_names_defined(path: Path) -> set[str]:
    """The ``_names`` a module defines: functions, classes, assigned names and attributes of ``self``."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            out.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            out.add(node.attr)
        elif isinstance(node, ast.arg):
            out.add(node.arg)
    return {name for name in out if name.startswith("_") and not name.startswith("__")}


def test_no_module_reaches_for_another_modules_private_names() -> None:
    defined = {module: _private_names_defined(path) for module, path in MODULES.items()}
    project_private = set().union(*defined.values())
    reaching = []
    for module, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and _owner(node.module or "") is not None:
                reaching += [f"{module}:{node.lineno} imports {node.module}.{a.name}" for a in node.names
                             if a.name.startswith("_") and not a.name.startswith("__")]
            elif (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                  and node.attr not in STDLIB_PRIVATE and node.attr in project_private
                  and node.attr not in defined[module]):
                reaching.append(f"{module}:{node.lineno} reads {ast.unparse(node)}")
    assert reaching == []


def test_no_two_classes_share_a_name() -> None:
    """One name per meaning: a class name says which of the project's types it is, wherever it is read."""
    where: dict[str, list[str]] = {}
    for module, path in MODULES.items():
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            if isinstance(node, ast.ClassDef):
                where.setdefault(node.name, []).append(module)
    assert {name: modules for name, modules in where.items() if len(modules) > 1} == {}
