"""The one training pipeline: an output directory in use is refused, before any work."""

from __future__ import annotations

import pytest
from roa_cli import run_main

import solvers
from sampling.training import _out_lock, train_system


def test_an_out_in_use_is_refused(tmp_path):
    system = solvers.seed_system()
    with _out_lock(tmp_path):
        with pytest.raises(ValueError, match=r"--out .* is in use by another training run \(pid \d+\)"):
            train_system(system, solvers.lyapunov_ellipsoid(system), out=tmp_path, budget=100)
        rc, _, err = run_main(["train", "--budget", "100", "--out", tmp_path])
        assert rc == 2 and "is in use by another training run" in err and err.count("\n") == 1, err
    assert not (tmp_path / "checkpoints").exists()   # nothing was started
    with _out_lock(tmp_path):   # released: the next run takes it
        pass
