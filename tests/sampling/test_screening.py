"""Where a model's screens read its look ahead (sampling/screening.py: screen_steps) and what fit_screen refuses."""

from types import SimpleNamespace

import numpy as np
import pytest

import solvers
from sampling.screening import screen_steps
from surrogate import StabilitySurrogate


def _model(steps=20, duration=0.3, system=None):
    system = system or solvers.seed_system()
    return SimpleNamespace(lookahead_=(duration, steps), system=system)


def test_shares_of_the_look_ahead_become_its_steps():
    assert screen_steps(_model(), (0.0, 0.25, 0.5, 0.75)) == [0, 5, 10, 15]
    assert screen_steps(_model(steps=8), (0.0, 0.25, 0.5, 0.75)) == [0, 2, 4, 6]
    assert screen_steps(_model(steps=2), (0.0, 0.25, 0.5, 0.75, 0.9)) == [0, 1]  # 0.75 and 0.9 of 2 round to its end
    assert screen_steps(SimpleNamespace(lookahead_=None, system=None), (0.0, 0.5)) == [0]
    for bad in ((), (1.0,), (-0.1,)):
        with pytest.raises(ValueError, match=r"must lie in \[0, 1\)"):
            screen_steps(_model(), bad)


def test_fit_screen_refuses_steps_it_cannot_read():
    plant = solvers.seed_system()
    rng = np.random.default_rng(0)
    z = rng.uniform(plant.lower, plant.upper, (300, 4))
    y = np.linalg.norm((z - plant.z0) / (plant.upper - plant.lower), axis=1) < 0.2
    model = StabilitySurrogate(plant, lookahead=0.3, hidden=(8,), n_members=1, epochs=2, out_of_domain="ignore").fit(z, y)
    for bad, message in (((0, 20), "up to, not including, the look ahead's 20 steps"), ((0, -1), "from 0"),
                         ((0, 0), "distinct"), ((0, 2.5), "integers"), ([], "non-empty"), (5, "non-empty list")):
        with pytest.raises(ValueError, match=message):
            model.fit_screen(z, z, steps=bad)
    plain = StabilitySurrogate(plant, hidden=(8,), n_members=1, epochs=2, out_of_domain="ignore").fit(z, y)
    with pytest.raises(ValueError, match=r"only 0 without a look ahead"):
        plain.fit_screen(z, z, steps=(0, 1))


def test_add_screen_trains_each_screen_for_the_epochs_asked():
    """``add_screen(epochs=...)`` reaches every screen of the cascade (``benchmarks/screen_cascade.py`` weighs
    epochs against the share the screens answer)."""
    from sampling.screening import add_screen

    plant = solvers.seed_system()
    rng = np.random.default_rng(1)
    z = rng.uniform(plant.lower, plant.upper, (300, 4))
    y = np.linalg.norm((z - plant.z0) / (plant.upper - plant.lower), axis=1) < 0.2
    model = StabilitySurrogate(plant, lookahead=0.3, hidden=(8,), n_members=1, epochs=2, out_of_domain="ignore").fit(z, y)
    cascade = add_screen(model, z, 0, n_fit=300, n_cal=300, at=(0.0, 0.5), epochs=3)
    assert cascade.steps == (0, 10)
    assert [s.record["epochs"] for s in cascade.screens] == [3, 3]


def test_the_screens_bands_take_reverse_time_ends_at_the_candidates_tolerance(monkeypatch):
    """The band a screen is distilled on around reverse-time ends (labelled by the model) runs them at
    ``CANDIDATE_RTOL``, as many as its size allows."""
    import sampling.screening as mod
    from sampling.evaluation import CANDIDATE_RTOL
    from solvers import lyapunov_ellipsoid

    plant = solvers.seed_system()
    rng = np.random.default_rng(0)
    z = rng.uniform(plant.lower, plant.upper, (300, 4))
    y = np.linalg.norm((z - plant.z0) / (plant.upper - plant.lower), axis=1) < 0.2
    model = StabilitySurrogate(plant, hidden=(8,), n_members=1, epochs=2, out_of_domain="ignore").fit(z, y)
    seen = []
    real = mod.reverse_time_ends

    def spy(*args, **kwargs):
        seen.append((args[3], kwargs.get("rtol")))
        return real(*args, **kwargs)

    monkeypatch.setattr(mod, "reverse_time_ends", spy)
    got = mod.screen_points(model, z, np.random.default_rng(1), 200, ellipsoid=lyapunov_ellipsoid(plant), horizon=2.25)
    assert seen == [(50, CANDIDATE_RTOL)] and len(got["band_reverse"]) == 200
