"""Imports go one way (issue 14): the module import graph of aer_robot, hardware and sim,
built from the source with ast (imports inside functions count, ``if TYPE_CHECKING:``
blocks do not), has no cycle among aer_robot's modules."""

from __future__ import annotations

import ast
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

import pytest

from aer_robot.errors import PlanError
from aer_robot.live.takes import plan_inputs
from aer_robot.live.timeline import plan_take
from aer_robot.mpi import Planner
from aer_robot.scene import load_scene

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("aer_robot", "hardware", "sim")
Graph = dict[str, set[str]]

#: Cross-layer edges known to close a cycle: none is left. (The last, hardware.cli ->
#: aer_robot.cli, went with issue 14's command line: each layer registers its commands
#: through the ``aer_robot.commands`` entry points and no layer below imports aer_robot.cli.)
KNOWN_CYCLE_EDGES: frozenset[tuple[str, str]] = frozenset()


#: folders of the checkout installed under the project's name (issue 14, 8): sim/x.py is
#: the module aer_robot.sim.x (aer_robot/sim links to sim/)
INSTALLED_UNDER_AER = ("sim", "hardware")


def module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    if parts[0] in INSTALLED_UNDER_AER:
        parts.insert(0, "aer_robot")
    return ".".join(parts)


def layer(module: str) -> str:
    """``sim``, ``hardware`` or ``aer_robot`` (the core) for a module of the project."""
    parts = module.split(".")
    if parts[0] == "aer_robot" and len(parts) > 1 and parts[1] in INSTALLED_UNDER_AER:
        return parts[1]
    return parts[0]


def _is_type_checking(test: ast.expr) -> bool:
    return ((isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
            or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


def _imports(node: ast.AST) -> Iterator[ast.Import | ast.ImportFrom]:
    """Every import statement under ``node`` at any depth, except in TYPE_CHECKING blocks
    (their ``else`` branches do run)."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.If) and _is_type_checking(child.test):
            for stmt in child.orelse:
                if isinstance(stmt, (ast.Import, ast.ImportFrom)):
                    yield stmt
                yield from _imports(stmt)
            continue
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            yield child
        yield from _imports(child)


def build_graph(root: Path, packages: Iterable[str] = PACKAGES) -> Graph:
    """module -> the modules of ``packages`` it imports. ``from pkg import x`` imports
    ``pkg.x`` when that is a module, else ``pkg``; relative imports are resolved."""
    files = {module_name(root, p): p for pkg in packages
             for p in sorted((root / pkg).rglob("*.py"))}
    graph: Graph = {}
    for mod, path in files.items():
        is_package = path.name == "__init__.py"
        out: set[str] = set()
        for imp in _imports(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(imp, ast.Import):
                out.update(a.name for a in imp.names if a.name in files)
                continue
            if imp.level:
                base = mod.split(".") if is_package else mod.split(".")[:-1]
                base = base[:len(base) - (imp.level - 1)]
                source = ".".join([*base, *([imp.module] if imp.module else [])])
            else:
                source = imp.module or ""
            for a in imp.names:
                if f"{source}.{a.name}" in files:
                    out.add(f"{source}.{a.name}")
                elif source in files:
                    out.add(source)
        # importing pkg.sub runs pkg/__init__ first, unless pkg is one of this module's own
        # packages (those are being imported already)
        own = {".".join(mod.split(".")[:k]) for k in range(1, mod.count(".") + 1)}
        if is_package:
            own.add(mod)
        for dep in list(out):
            parts = dep.split(".")
            for k in range(1, len(parts)):
                parent = ".".join(parts[:k])
                if parent in files and parent not in own:
                    out.add(parent)
        out.discard(mod)
        graph[mod] = out
    return graph


def cycles(graph: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for start in sorted(graph):
        if start in index:
            continue
        work: list[tuple[str, Iterator[str]]] = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in graph:
                    continue
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp: list[str] = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


def _edges_in(graph: Graph, members: Iterable[str]) -> list[str]:
    inside = set(members)
    return [f"{a} -> {b}" for a in sorted(inside) for b in sorted(graph[a] & inside)]


@pytest.fixture(scope="module")
def graph() -> Graph:
    return build_graph(REPO)


# ----- the graph builder itself --------------------------------------------------------
def _write(root: Path, files: Mapping[str, str]) -> None:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")


def test_builder_counts_function_imports_and_skips_type_checking(tmp_path: Path) -> None:
    _write(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/a.py": ("from typing import TYPE_CHECKING\nimport typing\n"
                     "if TYPE_CHECKING:\n    from pkg import b\nelse:\n    import pkg.e\n"
                     "if typing.TYPE_CHECKING:\n    import pkg.f\n"
                     "def g():\n    from pkg.c import thing\n    return thing\n"),
        "pkg/b.py": "", "pkg/c.py": "thing = 1\n", "pkg/e.py": "", "pkg/f.py": "",
    })
    g = build_graph(tmp_path, ["pkg"])
    assert g["pkg.a"] == {"pkg.c", "pkg.e"}


def test_builder_resolves_from_imports_and_relative_imports(tmp_path: Path) -> None:
    _write(tmp_path, {
        "pkg/__init__.py": "from pkg import sub\n",
        "pkg/sub/__init__.py": "from . import mod\nfrom .mod import value\n",
        "pkg/sub/mod.py": "from .. import helper_name\nfrom pkg import sub\nvalue = 1\n",
    })
    g = build_graph(tmp_path, ["pkg"])
    assert g["pkg"] == {"pkg.sub"}
    assert g["pkg.sub"] == {"pkg.sub.mod"}
    assert g["pkg.sub.mod"] == {"pkg", "pkg.sub"}  # a name of pkg imports pkg itself
    # a package importing its submodule that imports the package is a cycle
    assert cycles(g) == [["pkg", "pkg.sub", "pkg.sub.mod"]]


def test_builder_counts_the_package_a_submodule_import_runs(tmp_path: Path) -> None:
    """``from pkg.sub.mod import x`` outside pkg.sub runs pkg/sub/__init__ (whatever that
    imports); inside pkg.sub it does not add pkg.sub (already being imported)."""
    _write(tmp_path, {
        "pkg/__init__.py": "", "pkg/sub/__init__.py": "from pkg.sub import mod\n",
        "pkg/sub/mod.py": "from pkg.sub.other import y\nx = 1\n", "pkg/sub/other.py": "y = 1\n",
        "pkg/user.py": "from pkg.sub.mod import x\n",
    })
    g = build_graph(tmp_path, ["pkg"])
    assert g["pkg.user"] == {"pkg.sub", "pkg.sub.mod"}
    assert g["pkg.sub.mod"] == {"pkg.sub.other"}


def test_cycles_finds_each_component_once() -> None:
    g = {"a": {"b"}, "b": {"a", "c"}, "c": set(), "d": {"e"}, "e": {"f"}, "f": {"d"}}
    assert sorted(cycles(g)) == [["a", "b"], ["d", "e", "f"]]
    assert cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


# ----- the repository --------------------------------------------------------------------
def test_graph_covers_the_layers(graph: Graph) -> None:
    assert {"aer_robot.mpi", "aer_robot.timeplanner", "aer_robot.live.planner",
            "aer_robot.cli", "aer_robot.hardware.commands.perform", "aer_robot.sim.commands",
            "aer_robot.sim"} <= set(graph)
    assert "aer_robot.timeplanner.model" in graph["aer_robot.timeplanner.planner"]


def test_no_import_cycle_among_aer_robot_modules(graph: Graph) -> None:
    core = {m: {d for d in deps if layer(d) == "aer_robot"}
            for m, deps in graph.items() if layer(m) == "aer_robot"}
    found = cycles(core)
    assert not found, "import cycles in aer_robot:\n" + "\n".join(
        "  " + "; ".join(_edges_in(graph, c)) for c in found)


def test_no_import_cycle_anywhere(graph: Graph) -> None:
    """No cycle among any of the project's modules, sim's and hardware's included (a cycle
    inside hardware made ``import aer_robot.hardware.stiffness`` fail when it came first)."""
    found = cycles(graph)
    assert not found, "import cycles:\n" + "\n".join(
        "  " + "; ".join(_edges_in(graph, c)) for c in found)


def test_no_cross_layer_cycle_through_aer_robot(graph: Graph) -> None:
    cut = {m: {d for d in deps if (m, d) not in KNOWN_CYCLE_EDGES} for m, deps in graph.items()}
    found = [c for c in cycles(cut) if any(layer(m) == "aer_robot" for m in c)]
    assert not found, "import cycles through aer_robot:\n" + "\n".join(
        "  " + "; ".join(_edges_in(cut, c)) for c in found)


def test_known_cycle_still_exists(graph: Graph) -> None:
    """Keeps KNOWN_CYCLE_EDGES honest: once an edge is no longer imported, drop it there
    (the list is empty now, and no cross-layer cycle is left at all)."""
    gone = sorted(f"{a} -> {b}" for a, b in KNOWN_CYCLE_EDGES if b not in graph.get(a, set()))
    assert not gone, f"no longer imported, remove from KNOWN_CYCLE_EDGES: {gone}"
    assert not KNOWN_CYCLE_EDGES
    across = [c for c in cycles(graph) if len({layer(m) for m in c}) > 1]
    assert not across, "import cycles across layers:\n" + "\n".join(
        "  " + "; ".join(_edges_in(graph, c)) for c in across)


def test_no_layer_below_imports_the_command_line(graph: Graph) -> None:
    """The command line is on top: aer_robot.cli imports no other layer, and only the
    layers' command modules import it (aer_robot.sim.commands, aer_robot.hardware.commands)."""
    cli = [m for m in graph if m == "aer_robot.cli" or m.startswith("aer_robot.cli.")]
    assert {"aer_robot.cli", "aer_robot.cli.common", "aer_robot.cli.plan"} <= set(cli)
    for mod in cli:
        assert all(layer(d) == "aer_robot" for d in graph[mod]), (mod, graph[mod])
    users = sorted(m for m, deps in graph.items()
                   if m not in cli and any(d in cli for d in deps))
    assert users, "nothing registers commands"
    assert all(m.startswith(("aer_robot.sim.commands", "aer_robot.hardware.commands"))
               for m in users), users


def test_the_device_layer_is_at_the_bottom(graph: Graph) -> None:
    """aer_robot.hardware.dynamixel imports only itself; sim reaches hardware only through it."""
    device = [m for m in graph if m == "aer_robot.hardware.dynamixel"
              or m.startswith("aer_robot.hardware.dynamixel.")]
    assert {"aer_robot.hardware.dynamixel.models",
            "aer_robot.hardware.dynamixel.layout"} <= set(device)
    for mod in device:
        outside = {d for d in graph[mod] if not d.startswith("aer_robot.hardware.dynamixel")}
        assert not outside, (mod, sorted(outside))
    # importing the device package runs aer_robot/hardware/__init__ first: it imports nothing
    assert graph["aer_robot.hardware"] == set(), graph["aer_robot.hardware"]
    for mod in (m for m in graph if layer(m) == "sim"):
        hw = {d for d in graph[mod] if layer(d) == "hardware"} - {"aer_robot.hardware"}
        assert all(d.startswith("aer_robot.hardware.dynamixel") for d in hw), (mod, sorted(hw))
    assert "aer_robot.hardware.dynamixel.models" in graph["aer_robot.sim.servos"]


def test_the_core_planner_does_not_import_live(graph: Graph) -> None:
    core = ["aer_robot.mpi", *(m for m in graph if m.startswith("aer_robot.timeplanner"))]
    for mod in core:
        assert not {d for d in graph[mod] if d.startswith("aer_robot.live")}, mod


def test_callers_choose_the_take_timeline() -> None:
    """The MPI refuses a take scene (it used to switch to the live take timeline itself);
    plan_inputs plans it with the take timeline and any other scene with the MPI."""
    inputs = load_scene("greeting")
    assert plan_inputs(inputs).dumps() == Planner().plan(inputs).dumps()
    inputs.meta["settings"] = {**inputs.meta.get("settings", {}), "timeline": "take"}
    with pytest.raises(PlanError, match="plan_inputs"):
        Planner().plan(inputs)
    assert plan_inputs(inputs).dumps() == plan_take(inputs).dumps()
