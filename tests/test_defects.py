"""Defects found by probing as a new user (issue 9): each test failed before its fix."""

import errno
import os
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

import solvers
from sampling.checkpoint import RoundStore
from sampling.cli import main
from sampling.cli.query import read_points
from surrogate import StabilitySurrogate
from surrogate.files import atomic_write_json, remove_orphans
from surrogate.threshold import conservative_threshold

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    sysm = solvers.ODESystem(lambda t, x: -x, 2, [0, 0], [-1, -1], [1, 1], name="toy")
    z = np.random.default_rng(0).uniform(-1, 1, (64, 2))
    m = StabilitySurrogate(sysm, hidden=(4,), n_members=2, epochs=1, out_of_domain="ignore").fit(z, z[:, 0] > 0)
    return m, m.save(tmp_path_factory.mktemp("m") / "model.pt")


def test_csv_first_row_is_kept_and_a_bom_accepted(tmp_path):  # item 1
    p = tmp_path / "p.csv"
    p.write_bytes("\ufeff0.1,0.2\n0.3,0.4\n".encode())
    np.testing.assert_array_equal(read_points(p), [[0.1, 0.2], [0.3, 0.4]])
    p.write_bytes("\ufeffX1,x2\n0.3,0.4\n".encode())
    np.testing.assert_array_equal(read_points(p, ("x1", "x2")), [[0.3, 0.4]])


def test_threshold_above_one_says_so():  # item 2
    with pytest.warns(UserWarning, match="lies above 1, so no point will be called stable"):
        r = conservative_threshold([1.0, 1.0, 0.9, 0.1], [0, 1, 1, 0], 0.0)
    assert r.threshold > 1.0 and r.false_stable_rate == 0.0


@pytest.mark.slow
def test_disk_full_during_train_is_one_line(tmp_path, monkeypatch, capsys):  # item 3
    # torch.save streaming into a file that stops taking bytes raises RuntimeError ("unexpected pos"), a traceback
    import surrogate.files as files

    real = files.os.fdopen

    class Full:
        """A model file on a disk that fills up after its first kilobyte."""

        def __init__(self, f, name):
            self.f, self.name, self.n = f, name, 0

        def write(self, data):
            self.n += len(data)
            if "model" in self.name and self.n > 1000:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return self.f.write(data)

        def __getattr__(self, k):
            return getattr(self.f, k)

        def __enter__(self):
            return self

        def __exit__(self, *a):
            self.f.close()

    monkeypatch.setattr(files.os, "fdopen", lambda fd, mode: Full(real(fd, mode), os.readlink(f"/proc/self/fd/{fd}")))
    m = StabilitySurrogate(solvers.ODESystem(lambda t, x: -x, 2, [0, 0], [-1, -1], [1, 1]), hidden=(4,),
                           n_members=1, epochs=1).fit(np.random.default_rng(0).uniform(-1, 1, (16, 2)), np.arange(16) % 2 == 0)
    with pytest.raises(OSError, match="cannot write .*model.pt: No space left on device"):
        m.save(tmp_path / "model.pt")
    assert not list(tmp_path.glob(".*.tmp"))  # nothing left behind
    import sampling.learner as learner_mod

    init = learner_mod.ActiveLearner.__init__
    monkeypatch.setattr(learner_mod.ActiveLearner, "__init__", lambda self, *a, **k: init(
        self, *a, **{**k, "n_val": 60, "n_val_band": 20, "pool_size": 256}))
    rc = main(["train", "--budget", "60", "--batch-size", "20", "--test-points", "10", "--no-baseline", "--quiet",
               "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert rc != 0 and err.startswith("roa: error:") and err.strip().count("\n") == 0, err
    assert "No space left on device" in err and "Traceback" not in err


def test_checkpoint_without_an_array_is_one_line(tmp_path, model):  # item 3
    from sampling.state import LearnerState

    store = RoundStore(tmp_path)
    store.save({"round": 0, "history": {}}, {"z": np.zeros((2, 2))}, model[0])
    with pytest.raises(ValueError, match="is incomplete"):
        store.load_state(lambda p: StabilitySurrogate.load(p), np.ones(2))


def test_loaded_model_warns_out_of_domain(model):  # item 5
    m = StabilitySurrogate.load(model[1])
    assert m.out_of_domain == "warn"
    with pytest.warns(UserWarning):
        m.stable_proba([[5.0, 5.0]])
    assert StabilitySurrogate.load(model[1], out_of_domain="ignore").out_of_domain == "ignore"


def test_orphans_and_modes(tmp_path):  # item 7
    (tmp_path / ".state.json.abc.tmp").write_text("x")
    assert [p.name for p in remove_orphans(tmp_path)] == [".state.json.abc.tmp"]
    old = os.umask(0o027)
    try:
        atomic_write_json(tmp_path / "m.json", {})
        with open(tmp_path / "plain", "w"):
            pass
    finally:
        os.umask(old)
    assert (tmp_path / "m.json").stat().st_mode & 0o777 == (tmp_path / "plain").stat().st_mode & 0o777 == 0o640


def test_seconds_count_earlier_processes(tmp_path):  # item 7
    from sampling.checkpoint import RoundStore

    atomic_write_json(tmp_path / "state.json", {"history": {"rounds": [
        {"label_seconds": 2.0, "train_seconds": 1.5}, {"label_seconds": 1.0, "train_seconds": 0.5}]}})
    assert RoundStore(tmp_path).seconds_done() == 5.0 and RoundStore(tmp_path / "none").seconds_done() == 0.0


def test_version_matches_pyproject(capsys):  # item 7
    want = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"roa (wpp-roa) {want}"
