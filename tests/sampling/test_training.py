"""The one training pipeline: an output directory in use is refused, before any work."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest
from roa_cli import run_main

import solvers
from sampling.locks import output_lock
from sampling.training import train_system

ROOT = Path(__file__).resolve().parents[2]


def test_an_out_in_use_is_refused(tmp_path):
    system = solvers.seed_system()
    with output_lock(tmp_path):
        with pytest.raises(ValueError, match=r"--out .* is in use by another training run or study \(pid \d+\)"):
            train_system(system, solvers.lyapunov_ellipsoid(system), out=tmp_path, budget=100)
        rc, _, err = run_main(["train", "--budget", "100", "--out", tmp_path])
        assert rc == 2 and "is in use by another training run or study" in err and err.count("\n") == 1, err
    assert not (tmp_path / "checkpoints").exists()   # nothing was started
    with output_lock(tmp_path):   # released: the next run takes it
        pass


def test_settings_that_depend_on_the_dimension():
    """Below dimension 6 the seed case's settings; from 6 on fewer, larger rounds, a shorter last fit and,
    up to 10, the along labels, which a system of several stages does not get (its later states are no
    starts), and no patience: the budget ends the run.  The look ahead at every dimension, for several
    stages too."""
    import math

    from sampling.evaluation import BAND_CROSSINGS
    from sampling.defaults import (
        ALONG_TIMES, DEFAULT_BATCH, REVERSE_POOL, FINAL_EPOCHS, HIGH_DIM_BATCH, HIGH_DIM_FINAL_EPOCHS, HIGH_DIM_SCREEN_AT,
        HIGH_DIM_SCREEN_EPOCHS, HIGH_DIM_SCREEN_FIT, HIGH_DIM_VAL_BAND, LOOKAHEAD, PATIENCE, SCREEN_AT, SCREEN_FIT,
        VAL_BAND, defaults_for,
    )
    from surrogate.screen import SCREEN_EPOCHS

    seed = defaults_for(solvers.seed_system())
    assert seed == {"batch_size": DEFAULT_BATCH, "final_epochs": FINAL_EPOCHS, "along": (), "lookahead": LOOKAHEAD,
                    "n_val_band": VAL_BAND, "patience": PATIENCE, "screen_fit": SCREEN_FIT,
                    "band_crossings": BAND_CROSSINGS, "reverse_pool": REVERSE_POOL, "screen_at": SCREEN_AT,
                    "screen_epochs": SCREEN_EPOCHS}
    assert defaults_for(SimpleNamespace(dim=2, n_stages=3))["lookahead"] == LOOKAHEAD
    six = solvers.ODESystem(lambda t, x: -x, 6, [0.0] * 6, [-1.0] * 6, [1.0] * 6)
    high = {"batch_size": HIGH_DIM_BATCH, "final_epochs": HIGH_DIM_FINAL_EPOCHS, "along": ALONG_TIMES,
            "lookahead": LOOKAHEAD, "n_val_band": HIGH_DIM_VAL_BAND, "patience": None, "screen_fit": HIGH_DIM_SCREEN_FIT,
            "band_crossings": BAND_CROSSINGS, "reverse_pool": REVERSE_POOL, "screen_at": HIGH_DIM_SCREEN_AT,
            "screen_epochs": HIGH_DIM_SCREEN_EPOCHS}
    assert defaults_for(six) == high
    assert HIGH_DIM_SCREEN_EPOCHS < SCREEN_EPOCHS  # the screens learn from more points there
    assert SCREEN_AT == (0.0,) and HIGH_DIM_SCREEN_AT[0] == 0.0  # the plain screen first, at every dimension
    eight = solvers.PlantSystem(solvers.resolve_case(str(ROOT / "cases" / "three_strings.toml")))
    assert eight.dim == 8 and defaults_for(eight)["along"] == ALONG_TIMES
    twelve = SimpleNamespace(dim=12, n_stages=1)   # what defaults_for reads of a system
    assert defaults_for(twelve) == {**high, "along": ()}
    staged = SimpleNamespace(dim=8, n_stages=2)
    assert defaults_for(staged)["along"] == () and defaults_for(staged)["batch_size"] == HIGH_DIM_BATCH
    assert defaults_for(staged)["lookahead"] == LOOKAHEAD
    assert all(0 < a <= 0.15 and math.isfinite(a) for a in ALONG_TIMES)


def test_a_small_run_shrinks_its_bands_pool_and_screen_and_the_default_budget_takes_the_defaults():
    from sampling.defaults import (BAND_CROSSINGS, DEFAULT_BUDGET, HIGH_DIM_SCREEN_AT, HIGH_DIM_SCREEN_EPOCHS,
                                   HIGH_DIM_SCREEN_FIT, REVERSE_POOL, SCREEN_AT, SCREEN_FIT, SCREEN_POINTS, budget_settings,
                                   defaults_for)
    from surrogate.screen import SCREEN_EPOCHS

    low, high = defaults_for(SimpleNamespace(dim=4, n_stages=1)), defaults_for(SimpleNamespace(dim=12, n_stages=1))
    assert budget_settings(low, DEFAULT_BUDGET) == {"band_crossings": BAND_CROSSINGS, "reverse_pool": REVERSE_POOL,
                                                    "screen_fit": SCREEN_FIT, "screen_cal": SCREEN_POINTS,
                                                    "screen_at": SCREEN_AT, "screen_epochs": SCREEN_EPOCHS}
    assert budget_settings(high, DEFAULT_BUDGET)["screen_fit"] == HIGH_DIM_SCREEN_FIT
    assert budget_settings(low, 1000) == {"band_crossings": 50, "reverse_pool": 50, "screen_fit": 5000,
                                          "screen_cal": 5000, "screen_at": SCREEN_AT, "screen_epochs": SCREEN_EPOCHS}
    assert budget_settings(high, 10) == {"band_crossings": 50, "reverse_pool": 0, "screen_fit": 2000, "screen_cal": 2000,
                                         "screen_at": HIGH_DIM_SCREEN_AT,   # where the screens read does not shrink
                                         "screen_epochs": HIGH_DIM_SCREEN_EPOCHS}


@pytest.mark.filterwarnings("ignore:system. the integrator's tolerance decides labels")  # runs held near its saddles
def test_the_screens_train_for_the_epochs_the_settings_give(tmp_path, monkeypatch):
    from sampling import screening, training

    real = training.defaults_for
    monkeypatch.setattr(training, "defaults_for", lambda system: {**real(system), "screen_epochs": 3})
    seen = {}

    def spy(model, z_train, seed, **kw):  # the screens are the pipeline's last training step: stop there
        seen.update(kw)
        raise RuntimeError("stop")

    monkeypatch.setattr(screening, "add_screen", spy)
    system = solvers.ODESystem(lambda t, x: x**3 - x, 2, [0.0, 0.0], [-2.0, -2.0], [2.0, 2.0])  # basin |x_i| < 1
    with pytest.raises(RuntimeError, match="stop"):
        train_system(system, solvers.lyapunov_ellipsoid(system), out=tmp_path, budget=100, final_epochs=2,
                     round_epochs=2)
    assert seen["epochs"] == 3 and seen["at"] == real(system)["screen_at"]
