"""Fuzzing with hypothesis: case files, query inputs and store contents.

Every bad input gets a one-line error naming it; nothing crashes (another exception type), hangs
(a deadline per example) or silently answers wrong (a loaded case rebuilds the same system from
its own saved file; a query answers probabilities in [0, 1] for exactly the finite in-box rows; a
store read gives back exactly what was written, or refuses).
"""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest

import hypothesis  # noqa: E402,F401  a test dependency: a broken install fails here
from hypothesis import HealthCheck, example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import solvers  # noqa: E402
from solvers import CaseError, EquilibriumError, load_case, save_case, seed_case  # noqa: E402

FAST = settings(max_examples=25, deadline=5000, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def _one_line(exc: BaseException) -> None:
    msg = str(exc)
    assert msg and "\n" not in msg.strip(), f"not a one-line error: {msg!r}"


# ----------------------------------------------------------------------------- case files
@pytest.fixture(scope="module")
def seed_toml(tmp_path_factory) -> str:
    p = tmp_path_factory.mktemp("case") / "seed.toml"
    save_case(seed_case(), p)
    return p.read_text()


_NUMBER = re.compile(r"(?<![\w.])-?\d+(\.\d+)?([eE][-+]?\d+)?")
_VALUES = st.sampled_from(["0", "-1", "1e308", "-1e308", "nan", "inf", "\"x\"", "[]", "[1, 2]", "1e-300", "3",
                           "true", "{}", "", "0.5"])


@st.composite
def _edits(draw, text: str):
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["value", "drop", "dup", "cut", "garble"]))
        i = draw(st.integers(0, len(lines) - 1))
        if op == "value":
            hits = list(_NUMBER.finditer(lines[i]))
            if hits:
                m = hits[draw(st.integers(0, len(hits) - 1))]
                lines[i] = lines[i][:m.start()] + draw(_VALUES) + lines[i][m.end():]
        elif op == "drop":
            del lines[i]
        elif op == "dup":
            lines.insert(i, lines[i])
        elif op == "cut":
            lines = lines[: i + 1]
            lines[-1] = lines[-1][: draw(st.integers(0, len(lines[-1])))]
        else:
            lines[i] = draw(st.text(alphabet="=[]{}\"'#,.0123456789abc \t", max_size=12))
        if not lines:
            lines = [""]
    return "\n".join(lines) + "\n"


def _load_plant(path, text):
    """``(case, PlantSystem)`` of the case file ``text`` written to ``path``, or None after checking
    that its refusal is one line."""
    path.write_text(text)
    try:
        case = load_case(path)
        return case, solvers.PlantSystem(case)
    except (CaseError, EquilibriumError, ValueError) as exc:
        _one_line(exc)
        return None


@FAST
@given(data=st.data())
def test_fuzzed_case_files(tmp_path, seed_toml, data):
    loaded = _load_plant(tmp_path / "case.toml", data.draw(_edits(seed_toml)))
    if loaded is None:
        return
    case, system = loaded
    # accepted: the case is what it says; saving and loading it again gives the same system
    save_case(case, tmp_path / "again.toml")
    assert solvers.PlantSystem(load_case(tmp_path / "again.toml")).fingerprint == system.fingerprint
    assert np.all(np.isfinite(system.z0)) and np.all(system.lower < system.upper)


# ----------------------------------------------------------------------------- queries
@pytest.fixture(scope="module")
def model():
    from surrogate import StabilitySurrogate

    system = solvers.seed_system()
    z = np.random.default_rng(0).uniform(system.lower, system.upper, (300, 4))
    y = np.linalg.norm((z - system.z0) / (system.upper - system.lower), axis=1) < 0.25
    return StabilitySurrogate(system, hidden=(8,), n_members=2, epochs=3, seed=0, out_of_domain="ignore").fit(z, y)


_ELEMS = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64), st.integers(-10**30, 10**30))


@FAST
@given(rows=st.integers(0, 5), cols=st.sampled_from([0, 1, 3, 4, 5]), extra=st.booleans(), data=st.data(),
       dtype=st.sampled_from(["float64", "float32", "int64", "object", "str"]))
def test_fuzzed_queries(model, rows, cols, extra, dtype, data):
    vals = data.draw(st.lists(_ELEMS, min_size=rows * cols, max_size=rows * cols))
    z = np.array(vals, dtype=object).reshape(rows, cols)
    if extra:
        z = z[None]
    try:
        z = z.astype(dtype)
    except (OverflowError, ValueError):
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            p = model.stable_proba(z)
        except (ValueError, TypeError) as exc:
            _one_line(exc)
            return
    zf = np.asarray(z, dtype=np.float64).reshape(-1, 4)
    assert p.shape == (len(zf),)
    assert np.all(np.isfinite(zf)), "non-finite points answered instead of refused"
    assert np.all((p >= 0) & (p <= 1))


# ----------------------------------------------------------------------------- stores
@FAST
@given(which=st.sampled_from(["z", "label", "status", "source", "round"]), cut=st.integers(0, 200),
       flip=st.booleans(), pos=st.integers(0, 10**6), attr=st.sampled_from([None, "rows", "fingerprint", "dim"]),
       bad=st.sampled_from([-1, 10**9, "x", None, 2.5]))
def test_fuzzed_stores(tmp_path_factory, which, cut, flip, pos, attr, bad):
    import json

    from sampling.store import LabelStore, StoreError

    path = tmp_path_factory.mktemp("store") / "s.zarr"
    z = np.random.default_rng(1).normal(size=(100, 4))
    with LabelStore(path, "run", fingerprint="f" * 16, dim=4) as s:
        s.append(z, z[:, 0] > 0, kind="tlroa", horizon=2.25, source="acquired", round=3)
    chunks = [p for p in (path / "run" / which).rglob("*") if p.is_file() and p.name != "zarr.json"]
    raw = chunks[0].read_bytes()
    raw = raw[: min(cut, len(raw))] if not flip else bytes(b ^ (0xFF if i == pos % len(raw) else 0)
                                                           for i, b in enumerate(raw))
    chunks[0].write_bytes(raw)
    if attr is not None:
        meta = path / "run" / "zarr.json"
        d = json.loads(meta.read_text())
        d["attributes"][attr] = bad
        meta.write_text(json.dumps(d))
    try:
        with LabelStore(path, "run", fingerprint="f" * 16, dim=4) as s:
            got = s.read()
    except StoreError as exc:
        _one_line(exc)
        return
    # read without an error: it must be exactly what was written
    assert len(got) == 100
    np.testing.assert_array_equal(got.z, z)
    np.testing.assert_array_equal(got.label, z[:, 0] > 0)
    assert (got.round == 3).all()


# ----------------------------------------------------------------------------- network descriptions and scans
_ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


@FAST
@given(data=st.data())
def test_fuzzed_network_descriptions(tmp_path, data):
    """A mutated network description loads to a valid plant case, or is refused in one line."""
    text = data.draw(_edits((_ROOT / "cases" / "seed_network.toml").read_text()))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # a near-resonant fit band warns, and that is an answer too
        loaded = _load_plant(tmp_path / "net.toml", text)
    if loaded is None:
        return
    case, system = loaded
    assert np.all(np.isfinite(case.network.R)) and np.all(np.isfinite(case.network.L))
    assert np.all(np.isfinite(system.z0))


@pytest.fixture(scope="module")
def scan_csv(tmp_path_factory) -> str:
    from solvers.network.scan import Scan, write_scan_csv

    f = np.linspace(40.0, 60.0, 9)
    Z = np.stack([np.array([[1e-3 + 2j * np.pi * x * 2e-5, 2e-4 + 2j * np.pi * x * 1e-6],
                            [2e-4 + 2j * np.pi * x * 1e-6, 3e-4 + 2j * np.pi * x * 1.6e-5]]) for x in f])
    p = tmp_path_factory.mktemp("scan") / "scan.csv"
    write_scan_csv(Scan(f, Z, ("WT", "ST")), p)
    return p.read_text()


@FAST
@given(data=st.data(), sep=st.sampled_from([",", ";", "\t"]))
def test_fuzzed_scan_files(tmp_path, scan_csv, data, sep):
    """A mutated scan reads back to a scan whose fit is finite, or is refused in one line."""
    from solvers.network.scan import fit_scan, read_scan_csv

    text = data.draw(_edits(scan_csv.replace(",", sep)))
    p = tmp_path / "scan.csv"
    p.write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            scan = read_scan_csv(p)
            fit = fit_scan(scan, 50.0)
        except CaseError as exc:
            _one_line(exc)
            return
    assert np.all(np.diff(scan.f) > 0) and np.all(np.isfinite(fit.R)) and np.all(np.isfinite(fit.L))


# ----------------------------------------------------------------------------- the command line
@pytest.fixture(scope="module")
def model_path(model, tmp_path_factory):
    p = tmp_path_factory.mktemp("model") / "m.pt"
    model.save(p)
    return p


_CELLS = st.sampled_from(["0.1", "-3", "1e3", "nan", "inf", "x", "", "0,5", "1e400", "0x10", " 2 ", "4.5"])


@FAST
@given(rows=st.lists(st.lists(_CELLS, min_size=0, max_size=6), min_size=0, max_size=4),
       header=st.booleans(), sep=st.sampled_from([",", ";"]))
@example(rows=[["0.1", "-3", "1e3", "4.5"], [" 2 ", "0.1", "4.5", "-3"]], header=True, sep=",")  # answered
@example(rows=[["0.1", "x", "1e3", "4.5"]], header=False, sep=",")                               # refused
def test_fuzzed_cli_queries(model, model_path, tmp_path_factory, rows, header, sep):
    """``roa query`` on a generated CSV: exit 0 with the model's own answers, or exit 2 with one line."""
    from roa_cli import run_main

    d = tmp_path_factory.mktemp("q")
    lines = (["x1,x2,y1,y2"] if header else []) + [sep.join(r) for r in rows]
    (d / "p.csv").write_text("\n".join(lines) + "\n")
    rc, out, err = run_main(["query", model_path, d / "p.csv"])
    assert "Traceback" not in err
    if rows == [["0.1", "-3", "1e3", "4.5"], [" 2 ", "0.1", "4.5", "-3"]]:
        assert rc == 0, err   # the example that must be answered is
    if rc != 0:
        assert rc == 2 and err.startswith("roa: error:") and err.strip().count("\n") == 0, err
        return
    body = [ln for ln in out.splitlines() if ln and not ln.startswith("#")][1:]
    z = np.array([[float(v) for v in ln.split(",")[:4]] for ln in body])
    p = np.array([float(ln.split(",")[4]) for ln in body])
    assert np.all(np.isfinite(z)) and np.all((p >= 0) & (p <= 1))
    np.testing.assert_allclose(p, model.stable_proba(z), atol=1e-6)
