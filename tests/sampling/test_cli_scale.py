"""``roa fit`` from a store without simulating; ``--executor`` on tlroa and train; a locked store
refused by ``roa train`` in one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

import zarr  # noqa: E402,F401  a dependency: a broken install fails, not skips

import solvers  # noqa: E402
from sampling.cli import main  # noqa: E402
from sampling.store import LabelStore  # noqa: E402


def _run(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    system = solvers.seed_system()
    rng = np.random.default_rng(0)
    path = tmp_path_factory.mktemp("store") / "labels.zarr"
    with LabelStore(path, "tlroa-T2.25-seed0", fingerprint=system.fingerprint, dim=4,
                    attrs={"case": "seed", "kind": "tlroa", "horizon": 2.25}) as st:
        for source, n in (("uniform", 300), ("validation", 200)):
            z = rng.uniform(system.lower, system.upper, (n, 4))
            r = solvers.label_details(system, z, 2.25)
            st.append(z, r.labels, kind="tlroa", horizon=2.25, source=source, round=0,
                      time_to_region=r.time_to_region, status=r.status)
    return path


def test_fit_from_store_simulates_nothing(store, tmp_path, capsys, monkeypatch):
    import solvers.region.labels
    import solvers.region.runs

    def no_simulation(*a, **k):
        raise AssertionError("roa fit simulated")

    monkeypatch.setattr(solvers.region.labels, "label_details", no_simulation)
    monkeypatch.setattr(solvers.region.runs, "integrate", no_simulation)
    rc, out, err = _run(["fit", store, "--epochs", 5, "--out", tmp_path / "m"], capsys)
    assert rc == 0, err
    assert "fitted on 300 stored labels" in out
    m = json.loads((tmp_path / "m" / "metrics.json").read_text())
    assert m["training_rows"] == 300 and m["validation_rows"] == 200 and m["kind"] == "tlroa"
    from surrogate import StabilitySurrogate

    model = StabilitySurrogate.load(tmp_path / "m" / "model.pt", system=solvers.seed_system())
    assert model.stable_proba(np.zeros((1, 4)) + solvers.seed_system().z0).shape == (1,)


def test_fit_errors(store, tmp_path, capsys):
    for argv, frag in ((["fit", tmp_path / "none", "--out", tmp_path / "o"], "not a labelled-data store"),
                       (["fit", store, "--run", "other", "--out", tmp_path / "o"], "no run 'other'"),
                       (["fit", store, "--epochs", 0, "--out", tmp_path / "o"], "--epochs")):
        rc, _, err = _run(argv, capsys)
        assert rc == 2 and frag in err and err.count("\n") == 1, err


def test_bad_executor_is_one_line(tmp_path, capsys):
    for cmd in ("train", "tlroa"):
        rc, _, err = _run([cmd, "--executor", "processes=zero", "--out", tmp_path / "o"], capsys)
        assert rc == 2 and "--executor" in err and err.count("\n") == 1, err


def test_train_refuses_a_store_in_use(store, tmp_path, capsys):
    with LabelStore(store, "tlroa-T2.25-seed0", mode="a"):
        rc, _, err = _run(["train", "--budget", 60, "--quiet", "--no-baseline", "--store", store,
                           "--out", tmp_path / "o"], capsys)
    assert rc == 2 and "being written by another run" in err and err.count("\n") == 1, err


@pytest.mark.slow
def test_tlroa_on_a_process_pool(tmp_path, capsys):
    rc, out, err = _run(["tlroa", "--n-initial", 8, "--samples", 2, "--executor", "processes=1",
                         "--out", tmp_path / "t"], capsys)
    assert rc == 0, err
    here = solvers.reverse_time_tlroa(solvers.seed_system(), 2.25, 8, n_samples=2)
    with np.load(tmp_path / "t" / "tlroa.npz") as f:
        np.testing.assert_array_equal(f["status"], here.status)
        np.testing.assert_allclose(f["interior"], here.interior, rtol=0, atol=1e-8)
