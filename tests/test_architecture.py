"""The package's import graph has no cycle (docs/architecture.md, "Import rules"): every
``import`` of a vtts_jax module, at module level or inside a function, is an edge."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "vtts_jax"


def import_graph() -> dict[str, set[str]]:
    """module -> the vtts_jax modules it imports (a package's lazy exports are strings, not
    edges)."""
    mods = {}
    for p in PACKAGE.rglob("*.py"):
        name = ".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts)
        mods[name.removesuffix(".__init__")] = p
    graph = {m: set() for m in mods}
    for m, p in mods.items():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for a in node.names:
                    sub = f"{node.module}.{a.name}"
                    graph[m].add(sub if sub in mods else node.module)
            elif isinstance(node, ast.Import):
                graph[m].update(a.name for a in node.names)
        graph[m] = {t for t in graph[m] if t in mods and t != m}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_finder_sees_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycles():
    graph = import_graph()
    assert "vtts_jax.track.params" in graph["vtts_jax.track.factory"]
    assert cycles(graph) == []


def test_soil_solver_keyword_defaults_are_the_config_tables():
    import inspect

    from vtts_jax.soil.run_config import SolverTable, TimeTable
    from vtts_jax.soil.solver.simulate import RAYLEIGH_HZ, SoilSolver

    params = inspect.signature(SoilSolver).parameters
    shared = 0
    for table in (TimeTable(), SolverTable()):
        for name in vars(table):
            if name in params:  # None: the table's value (each default written once)
                assert params[name].default is None, (type(table).__name__, name)
                shared += 1
    assert shared >= 11
    assert params["rayleigh_hz"].default is None
    assert params["solver"].default is None and params["time"].default is None
    assert RAYLEIGH_HZ == (SolverTable().rayleigh_f1_hz, SolverTable().rayleigh_f2_hz)


def test_calibration_keyword_defaults_are_the_config_table():
    import dataclasses
    import inspect

    from vtts_jax.calibrate.config import CalibrationTable
    from vtts_jax.calibrate.fit import calibrate
    from vtts_jax.calibrate.optimise import Optimiser

    table = CalibrationTable()
    opt = {f.name: f.default for f in dataclasses.fields(Optimiser)}
    assert opt.pop("method") == table.optimiser
    for name, value in opt.items():
        if hasattr(table, name):
            assert value == getattr(table, name), name
    params = inspect.signature(calibrate).parameters
    assert params["misfit_kind"].default == table.misfit
    for name in ("band", "phase_weight", "uncertainty", "gradient", "point_weights"):
        assert params[name].default == getattr(table, name), name


def test_every_lazy_export_resolves():
    import importlib

    for pkg in ("vtts_jax.soil", "vtts_jax.soil.mesh", "vtts_jax.soil.fem", "vtts_jax.track"):
        mod = importlib.import_module(pkg)
        for name in mod.__all__:
            assert getattr(mod, name) is not None, (pkg, name)
