"""The layering of the packages, read from every module's imports (those inside functions too).

``solvers`` (physics and numerics) imports neither of the others; ``surrogate`` (learning and
the geometry of a learned set) imports no solver and no sampling code; ``sampling`` joins them.
No two modules import each other, directly or round a cycle; no library module exceeds 600
lines and no function or method 150 (docs/architecture.md).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("solvers", "surrogate", "sampling")
#: Which packages each may import.
ALLOWED = {"solvers": {"solvers"}, "surrogate": {"surrogate"}, "sampling": {"solvers", "surrogate", "sampling"}}
#: The layers inside ``solvers``, lowest first: a module imports its own subpackage and those of lower
#: rank only (network and faults share a rank and import neither each other); the modules directly in
#: ``solvers`` (case files, the package's re-exports) sit above them all but the studies, which read case files.
SOLVER_LAYERS = {"solvers.ode": 0, "solvers.region": 1, "solvers.plant": 2, "solvers.network": 3, "solvers.faults": 3,
                 "solvers.studies": 5}
SOLVER_TOP = 4
MAX_LINES = 600
MAX_FUNCTION_LINES = 150


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            parts = p.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """Every project module ``name`` imports, at any depth of its code."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(up + ([node.module] if node.module else []))
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        found |= {t for t in targets if t in MODULES}
    return found - {name}


GRAPH = {m: _imports(m, p) for m, p in MODULES.items()}


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_follow_the_layers(module):
    pkg = module.split(".")[0]
    bad = sorted(t for t in GRAPH[module] if t.split(".")[0] not in ALLOWED[pkg])
    assert not bad, f"{module} imports {bad}, against the layers {ALLOWED}"


def test_no_import_cycle():
    """Tarjan's strongly connected components of the module graph (a package's __init__ re-exports: left out)."""
    graph = {m: {t for t in ts if t not in PACKAGES} for m, ts in GRAPH.items() if m not in PACKAGES}
    index, low, stack, on, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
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
                cycles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


def test_a_cycle_would_be_found(monkeypatch):
    """The check itself: two modules importing each other make a cycle it reports."""
    monkeypatch.setitem(GRAPH, "solvers.plant.case", GRAPH["solvers.plant.case"] | {"solvers.region.labels"})
    monkeypatch.setitem(GRAPH, "solvers.region.labels", GRAPH["solvers.region.labels"] | {"solvers.plant.case"})
    with pytest.raises(AssertionError, match="import cycles"):
        test_no_import_cycle()


def _solver_layer(module: str) -> tuple[str, int]:
    """The subpackage of a ``solvers`` module and its rank (:data:`SOLVER_LAYERS`)."""
    sub = ".".join(module.split(".")[:2])
    return (sub, SOLVER_LAYERS[sub]) if sub in SOLVER_LAYERS else ("solvers", SOLVER_TOP)


def _against_solver_layers(module: str, targets) -> list[str]:
    sub, rank = _solver_layer(module)
    bad = []
    for t in targets:
        if not t.startswith("solvers.") or t in PACKAGES:
            continue
        tsub, trank = _solver_layer(t)
        if tsub != sub and trank >= rank:
            bad.append(t)
    return sorted(bad)


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m.startswith("solvers.")))
def test_solvers_layers_import_downwards(module):
    bad = _against_solver_layers(module, GRAPH[module])
    assert not bad, f"{module} imports {bad}: against the layer order {SOLVER_LAYERS} (docs/architecture.md)"


def test_an_upward_import_would_be_found():
    assert _against_solver_layers("solvers.ode.system", {"solvers.plant.model"}) == ["solvers.plant.model"]
    assert _against_solver_layers("solvers.network.scan", {"solvers.faults.clearing"}) == ["solvers.faults.clearing"]
    assert _against_solver_layers("solvers.faults.clearing", {"solvers.plant.case", "solvers.faults.scenario"}) == []
    assert _against_solver_layers("solvers.case_files", {"solvers.network.reduction"}) == []


def test_every_solvers_module_is_in_a_layer():
    loose = sorted(m for m in MODULES if m.count(".") == 1 and m.startswith("solvers.")
                   and m not in SOLVER_LAYERS and m != "solvers.case_files")
    assert not loose, f"{loose} sit directly in solvers/: put each in its layer's subpackage"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_stay_readable(module):
    n = len(MODULES[module].read_text().splitlines())
    assert n <= MAX_LINES, f"{module} has {n} lines, more than {MAX_LINES}: split it by concept"


def _long_functions(source: str, limit: int) -> list[str]:
    """``name (n lines)`` of every function or method in ``source`` longer than ``limit`` lines."""
    return [f"{n.name} ({n.end_lineno - n.lineno + 1} lines)" for n in ast.walk(ast.parse(source))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.end_lineno - n.lineno + 1 > limit]


@pytest.mark.parametrize("module", sorted(MODULES))
def test_functions_stay_readable(module):
    long = _long_functions(MODULES[module].read_text(), MAX_FUNCTION_LINES)
    assert not long, f"{module}: {', '.join(long)} over {MAX_FUNCTION_LINES} lines: split them into steps"


def test_a_long_function_would_be_found():
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    assert _long_functions(f"def f():\n{body}\n", MAX_FUNCTION_LINES) == [f"f ({MAX_FUNCTION_LINES + 1} lines)"]
    assert _long_functions("def g():\n    return 1\n", MAX_FUNCTION_LINES) == []


#: The label horizons' values [s] and their one home (solvers.region.labels.DEFAULT_HORIZON, ROA_HORIZON).
HORIZONS = (2.25, 10.0)


def _literal_horizons(source: str) -> list[str]:
    """``name = value`` of every parameter or field whose name holds "horizon" and whose default is a
    literal horizon (:data:`HORIZONS`), instead of the constant that is its home."""
    out = []
    for n in ast.walk(ast.parse(source)):
        pairs = []
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = n.args
            pos = a.posonlyargs + a.args
            pairs += list(zip(pos[len(pos) - len(a.defaults):], a.defaults))
            pairs += [(k, d) for k, d in zip(a.kwonlyargs, a.kw_defaults) if d is not None]
            pairs = [(k.arg, d) for k, d in pairs]
        elif isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name) and n.value is not None:
            pairs = [(n.target.id, n.value)]
        elif isinstance(n, ast.Call) and getattr(n.func, "attr", None) in ("get", "setdefault") and len(n.args) == 2:
            key = n.args[0]
            if isinstance(key, ast.Constant) and isinstance(key.value, str):
                pairs = [(key.value, n.args[1])]
        out += [f"{k} = {d.value}" for k, d in pairs
                if "horizon" in k and isinstance(d, ast.Constant) and d.value in HORIZONS]
    return out


@pytest.mark.parametrize("module", sorted(MODULES))
def test_horizon_defaults_come_from_their_home(module):
    if module == "solvers.region.labels":  # the home itself
        return
    found = _literal_horizons(MODULES[module].read_text())
    assert not found, f"{module}: {', '.join(found)}: use solvers.region.labels.DEFAULT_HORIZON / ROA_HORIZON"


def test_a_literal_horizon_would_be_found():
    src = ("def f(x, horizon=2.25, *, roa_horizon: float = 10.0):\n    pass\n"
           "class C:\n    horizon: float = 2.25\n"
           "h = d.get('horizon', 2.25)\n")
    assert _literal_horizons(src) == ["horizon = 2.25", "roa_horizon = 10.0", "horizon = 2.25", "horizon = 2.25"]
    assert _literal_horizons("def f(horizon=DEFAULT_HORIZON, t_max=10.0):\n    pass\n") == []


#: The modules that may take an :class:`~sampling.locks.ExclusiveLock` themselves: its home, whose
#: ``output_lock`` is the one lock of an output directory, and the label store's own lock file.
LOCK_HOMES = {"sampling.locks", "sampling.store"}


def _lock_calls(source: str) -> int:
    """Calls of ``ExclusiveLock(...)`` in ``source``."""
    return sum(isinstance(n, ast.Call) and getattr(n.func, "id", getattr(n.func, "attr", None)) == "ExclusiveLock"
               for n in ast.walk(ast.parse(source)))


@pytest.mark.parametrize("module", sorted(MODULES))
def test_an_output_directory_is_locked_through_output_lock(module):
    if module in LOCK_HOMES:
        return
    assert not _lock_calls(MODULES[module].read_text()), (
        f"{module} takes an ExclusiveLock of its own: lock an --out with sampling.locks.output_lock")


def test_a_lock_of_its_own_would_be_found():
    assert _lock_calls("from x import ExclusiveLock\nlock = ExclusiveLock(out / '.lock', ValueError)\n") == 1
    assert _lock_calls("import sampling.locks as L\nL.ExclusiveLock(p, e)\n") == 1
    assert _lock_calls("with output_lock(out):\n    pass\n") == 0


def _private_uses(source: str) -> list[str]:
    """Private names of other modules that ``source`` uses: ``obj._name`` on anything but ``self`` and
    ``cls``, and ``from module import _name``."""
    out = []
    for n in ast.walk(ast.parse(source)):
        if isinstance(n, ast.Attribute) and n.attr.startswith("_") and not n.attr.startswith("__"):
            if not (isinstance(n.value, ast.Name) and n.value.id in ("self", "cls")):
                out.append(f".{n.attr}")
        elif isinstance(n, ast.ImportFrom) and n.module != "__future__":
            out += [a.name for a in n.names if a.name.startswith("_")]
    return out


@pytest.mark.parametrize("script", sorted((ROOT / "benchmarks").glob("*.py")), ids=lambda p: p.name)
def test_benchmarks_use_public_names_only(script):
    """A benchmark measures what a user can call: no private method, attribute or function of the project."""
    found = [u for u in _private_uses(script.read_text()) if u not in (".__name__",)]
    assert not found, f"{script.name} uses private names: {sorted(set(found))}"


def test_a_private_use_would_be_found():
    src = "from sampling.evaluation import _nearest\nthr = model._threshold()\nself._x = 1\nprint(f.__name__)\n"
    assert _private_uses(src) == ["_nearest", "._threshold"]


#: Names with a leading underscore that their library documents as public (``os._exit``: leave at once, as a
#: killed worker does).
PUBLIC_UNDERSCORED = {"_exit"}


def _own_module(test: Path) -> str | None:
    """The project module a test file mirrors: ``tests/a/b/test_c.py`` (or ``test_c_more.py``) tests ``a.b.c``;
    None for a test of no single module."""
    rel = test.relative_to(ROOT / "tests")
    package, stem = ".".join(rel.parts[:-1]), rel.stem.removeprefix("test_")
    leaves = [name.rpartition(".")[2] for name in MODULES if name.rpartition(".")[0] == package]
    fits = [leaf for leaf in leaves if stem == leaf or stem.startswith(leaf + "_")]
    return f"{package}.{max(fits, key=len)}" if fits else None


def _private_names(source: str) -> set[str]:
    """Every name with a leading underscore that ``source`` defines, assigns, imports or reads."""
    out = set()
    for n in ast.walk(ast.parse(source)):
        for v in (getattr(n, "name", None), getattr(n, "id", None), getattr(n, "attr", None), getattr(n, "arg", None)):
            if isinstance(v, str) and v.startswith("_") and not v.startswith("__"):
                out.add(v)
    return out


def _foreign_private_uses(source: str, own: str | None) -> list[str]:
    """Private names of project modules other than ``own`` that the test ``source`` uses: ``from module import
    _name``, and ``obj._name`` on anything but ``self`` and ``cls`` where ``own`` has no such name."""
    mine = _private_names(MODULES[own].read_text()) if own else set()
    out = []
    for n in ast.walk(ast.parse(source)):
        if isinstance(n, ast.Attribute) and n.attr.startswith("_") and not n.attr.startswith("__"):
            if not (isinstance(n.value, ast.Name) and n.value.id in ("self", "cls")) and (
                    n.attr not in mine | PUBLIC_UNDERSCORED):
                out.append(f"{ast.unparse(n)} (line {n.lineno})")
        elif isinstance(n, ast.ImportFrom) and n.module in MODULES and n.module != own:
            out += [f"from {n.module} import {a.name} (line {n.lineno})" for a in n.names if a.name.startswith("_")]
    return out


@pytest.mark.parametrize("test", sorted((ROOT / "tests").rglob("*.py")), ids=lambda p: str(p.relative_to(ROOT)))
def test_tests_use_private_names_of_their_own_module_only(test):
    """A test may reach into the module it mirrors (its unit's internals); of every other module of the project it
    uses what a user can call."""
    found = _foreign_private_uses(test.read_text(), _own_module(test))
    assert not found, f"{test.relative_to(ROOT)} uses private names of other modules: {found}"


def test_a_foreign_private_use_would_be_found():
    assert _own_module(ROOT / "tests/solvers/plant/test_compiled.py") == "solvers.plant.compiled"
    assert _own_module(ROOT / "tests/surrogate/test_estimator_lookahead.py") == "surrogate.estimator"
    assert _own_module(ROOT / "tests/sampling/test_cli_cct.py") == "sampling.cli"
    assert _own_module(ROOT / "tests/test_bad_inputs.py") is None
    src = ("from solvers.plant.compiled import _step_rows\nfrom sampling.evaluation import _nearest\n"
           "compiled._failed\nlearner._reverse(d)\nos._exit(1)\nself._x = 1\n")
    assert _foreign_private_uses(src, "solvers.plant.compiled") == [
        "from sampling.evaluation import _nearest (line 2)", "learner._reverse (line 4)"]
    assert len(_foreign_private_uses(src, None)) == 4
