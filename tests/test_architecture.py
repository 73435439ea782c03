"""The shape of the source tree: no import cycle among ibmflow's modules, no source file over 400
lines, the DEM sweeps compiled without reference counting."""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "ibmflow"
MAX_LINES = 400


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in PACKAGE.rglob("*.py")}


def import_time_edges(name: str, path: Path, known: set[str]) -> set[str]:
    """The ibmflow modules ``name`` imports when it is imported: the statements at module level
    (also inside if/try at that level), not those in functions, which run later. Importing
    a.b.c imports a and a.b first; a module's own parent packages are left out (Python runs
    them before the module, and a package that imports its submodules is no cycle)."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    found: set[str] = set()

    def visit(body):
        for node in body:
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = name.split(".") if is_pkg else name.split(".")[:-1]
                    anchor = anchor[:len(anchor) - node.level + 1]
                    base = ".".join(anchor + ([base] if base else []))
                found.add(base)
                found.update(f"{base}.{a.name}" for a in node.names)  # a submodule, if it is one
            elif isinstance(node, (ast.If, ast.Try)):
                if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                    continue
                visit(node.body)
                visit(getattr(node, "orelse", []))
                for h in getattr(node, "handlers", []):
                    visit(h.body)
                visit(getattr(node, "finalbody", []))

    visit(tree.body)
    out = set()
    for mod in found:
        parts = mod.split(".")
        for i in range(1, len(parts) + 1):  # importing a.b.c imports a and a.b first
            m = ".".join(parts[:i])
            if m in known and m != name and not name.startswith(m + "."):
                out.add(m)
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan 1972)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def strong(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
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

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def test_the_walker_finds_a_cycle():
    # the check can fail: a two-module cycle is found
    assert cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]


def test_no_import_cycle_in_the_package():
    mods = modules()
    known = set(mods)
    graph = {m: import_time_edges(m, p, known) for m, p in mods.items()}
    assert cycles(graph) == []


def test_the_registry_imports_no_built_in():
    # the built-ins are a table of "module:attr" strings, imported on first use of a kind
    mods = modules()
    edges = import_time_edges("ibmflow.registry", mods["ibmflow.registry"], set(mods))
    assert edges <= {"ibmflow"}, edges


def test_no_source_file_over_the_limit():
    long = {str(p.relative_to(SRC)): n for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert long == {}


def test_the_dem_sweeps_compile_without_reference_counting():
    # dem/loop.py compiles its per-pair and per-particle sweeps with numba's private option
    # _nrt=False (no atomic increment/decrement per array use): check that it took effect in the
    # compiled code, and that without it the same function does count references
    import numba
    import numpy as np
    from numba import njit

    from ibmflow.dem import DemSolver
    from ibmflow.dem import loop
    from ibmflow.dem.records import Loads
    from ibmflow.interactions.spring_dashpot import SpringDashpot
    from ibmflow.particles import ParticleState

    if not loop.NO_REFCOUNT:
        pytest.skip("this numba has no _nrt option: the loop compiles with reference counting")
    r = 0.5e-6
    st = ParticleState(position=[[1e-6, 2e-6, 2e-6], [2.05e-6, 2e-6, 2e-6]],
                       velocity=[[1e-3, 0, 0], [0, 0, 0]], angular_velocity=np.zeros((2, 3)),
                       radius=[r, r], density=[2500.0, 2500.0], constraint=[0, 0])
    params = SpringDashpot.Params(**SpringDashpot.example)
    dem = DemSolver(st, [params], [4e-6] * 3, [True] * 3)
    dt, z = 1e-9, np.zeros((1, 3))
    terms, active = np.zeros((len(dem._pairs), 6)), np.zeros(len(dem._pairs), np.uint8)
    cols, colpairs = dem._mod.columns(dem._pairs, len(st))
    args = {"_pair_forces": (dem._numbered(), dem._v, dem._w, dem._box(), dem._P, dem._pairs,
                             dem.rows, dem.hist, dem.cut, dt),
            "_pair_terms": (dem._numbered(), dem._v, dem._w, dem._box(), dem._P, dem._pairs,
                            dem.rows, dem.hist, dem.cut, dt, terms, active),
            "_gather_pairs": (dem._numbered(), dem.rows, cols, colpairs, terms, active),
            "_sweep": (True, dt, dem._numbered(), dem._box(),
                       Loads(0, z, z, np.array([[1.0, dt / 2, 1.0, dt / 2]])), dem._P,
                       dem.wall_hist, dem.cut, np.zeros(len(st)), False, dem.rows, dem.rows,
                       dem.rows, np.zeros((0, 6)), np.zeros(0, np.uint8))}
    args["_sweep_threads"] = args["_sweep"]
    for name, values in args.items():
        compiled = getattr(dem._mod, name)
        assert compiled.targetoptions.get("_nrt") is False, name
        if compiled.targetoptions.get("parallel"):
            continue  # its loop body is compiled apart, out of inspect_llvm's sight
        sig = tuple(numba.typeof(v) for v in values)
        fresh = njit(**loop.NO_REFCOUNT)(compiled.py_func)
        fresh.compile(sig)
        assert "NRT_incref" not in fresh.inspect_llvm(sig), name
        counted = njit(compiled.py_func)
        counted.compile(sig)
        assert "NRT_incref" in counted.inspect_llvm(sig), name
