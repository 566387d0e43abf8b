"""ActiveLearner on a system whose region of attraction is known in closed form.

In polar coordinates ``r' = -r (1 - r^2)`` (no rotation), i.e. ``z' = -z (1 - |z|^2)``: the
origin is stable, the unit circle is a repelling set of equilibria and everything outside it
diverges, so RoA = the open unit disc.  The domain box is [-1.5, 1.5]^2 (the disc covers 35 % of
it).  With ``A = -I`` the Lyapunov matrix is ``P = I / 2`` and the initial region at level c is
``|z|^2 <= 2 c``; ``u = r^2`` obeys the logistic ``u' = -2 u (1 - u)``, so the TLRoA(T) is the
disc ``u0 <= 2c / (2c + e^{-2T} (1 - 2c))``.
"""

import math

import numpy as np
import pytest
import torch

from sampling import ActiveLearner
from solvers import ODESystem
from solvers.region.labels import ROA_HORIZON
from surrogate import StabilitySurrogate


LEVEL = 1e-3
HORIZON = 3.0
BUDGET, BATCH = 400, 100
KW = dict(horizon=HORIZON, n_val=300, n_val_band=100, pool_size=1024)


def tlroa_r2(T, level=LEVEL):
    c = 2 * level
    return c / (c + np.exp(-2 * T) * (1 - c))


def fresh_points(n=4000, seed=12345):
    return np.random.default_rng(seed).uniform(-1.5, 1.5, (n, 2))


def accuracy(model, r2):
    z = fresh_points()
    return float(np.mean(model.predict(z, threshold=0.5) == ((z**2).sum(1) < r2)))


@pytest.fixture(scope="module")
def roa_run(system, template, tmp_path_factory):
    learner = ActiveLearner(system, template, kind="roa", seed=0, workdir=tmp_path_factory.mktemp("roa"), **KW)
    model, history = learner.run(label_budget=BUDGET, batch_size=BATCH)
    return learner, model, history


def test_closed_form_premises(system):
    """The test system is what the docstring says (guards the tests below)."""
    from solvers import label, lyapunov_ellipsoid

    ell = lyapunov_ellipsoid(system)
    assert ell.level == LEVEL and np.allclose(ell.P, np.eye(2) / 2)
    z = fresh_points(400, 1)
    r2 = (z**2).sum(1)
    far = np.abs(r2 - 1) > 1e-3
    assert np.array_equal(label(system, z, kind="roa", ellipsoid=ell)[far], (r2 < 1)[far])   # settles within 10 s
    far = np.abs(r2 - tlroa_r2(HORIZON)) > 1e-3
    assert np.array_equal(label(system, z, HORIZON, "tlroa", ellipsoid=ell)[far], (r2 < tlroa_r2(HORIZON))[far])


def test_roa_model_matches_unit_disc(roa_run):
    _, model, _ = roa_run
    assert accuracy(model, 1.0) >= 0.97
    # boundary ring: still mostly right on both sides
    rng = np.random.default_rng(7)
    phi, r = rng.uniform(0, 2 * np.pi, 500), rng.uniform(0.8, 1.2, 500)
    z = np.stack([r * np.cos(phi), r * np.sin(phi)], 1)
    far = np.abs(r - 1) > 0.05
    assert np.mean(model.predict(z[far], threshold=0.5) == (r[far] < 1)) >= 0.9


def test_tlroa_model_matches_tlroa_disc(system, template):
    learner = ActiveLearner(system, template, kind="tlroa", seed=0, **KW)
    model, history = learner.run(label_budget=BUDGET, batch_size=BATCH)
    r2 = tlroa_r2(HORIZON)  # radius ~0.67, a proper subset of the RoA
    assert accuracy(model, r2) >= 0.97
    # it learned the time-limited set, not the RoA: the ring 0.8 < r < 0.95 is called unstable
    phi = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    ring = np.stack([0.88 * np.cos(phi), 0.88 * np.sin(phi)], 1)
    assert np.mean(model.predict(ring, threshold=0.5)) < 0.1
    assert model.kind == "tlroa" and model.horizon == HORIZON
    assert history.stopped.startswith("label budget")


def test_history_accounting(roa_run):
    learner, model, history = roa_run
    rounds = history.rounds
    assert [r["round"] for r in rounds] == list(range(len(rounds))) and len(rounds) >= 3
    used = [r["labels_used"] for r in rounds]
    assert all(b > a for a, b in zip(used, used[1:]))
    assert max(used) <= BUDGET and used[-1] == BUDGET
    assert history.stopped == f"label budget of {BUDGET} spent"
    n_pts = [r["n_points"] for r in rounds]
    assert all(b > a for a, b in zip(n_pts, n_pts[1:]))
    data = learner.data_
    assert n_pts[-1] == len(data["z"]) == len(data["y"]) == len(data["source"])
    assert rounds[-1]["n_stable"] == int(data["y"].sum())
    # labels used = forward labels + reverse-time runs
    n_forward = int(np.sum(data["source"] != 1))
    assert used[-1] == n_forward + sum(r["reverse_runs"] for r in rounds)
    for r in rounds:
        for key in ("val_uniform", "val_band"):
            assert 0.0 <= r[key]["accuracy"] <= 1.0
        assert r["val_uniform"]["n"] == KW["n_val"] and r["val_band"]["n"] == KW["n_val_band"]
    meta = model.metadata_["active_learning"]
    assert meta["labels_used"] == used[-1] and meta["rounds"] == len(rounds) - 1
    # a fresh roa model records the horizon its labels answer, not the reverse runs' T
    assert model.kind == "roa" and model.horizon == learner.label_horizon == ROA_HORIZON != HORIZON
    assert learner.new_model().horizon == ROA_HORIZON


def test_labelled_data_agree_with_closed_form(roa_run):
    learner, _, _ = roa_run
    z, y, src = learner.data_["z"], learner.data_["y"], learner.data_["source"]
    assert set(np.unique(src)) == {0, 1, 2}
    r = np.hypot(z[:, 0], z[:, 1])
    assert np.all(np.abs(z) <= 1.5)
    # reverse-time samples are stable and lie inside the disc
    assert y[src == 1].all() and np.all(r[src == 1] < 1)
    # forward labels are the RoA labels (away from the repelling circle itself)
    fwd, far = src != 1, np.abs(r - 1) > 1e-3
    assert np.array_equal(y[fwd & far], (r < 1)[fwd & far])
    # acquisition concentrates on the boundary, unlike the uniform design
    assert np.median(np.abs(r[src == 2] - 1)) < 0.5 * np.median(np.abs(r[src == 0] - 1))
    # validation sets: labelled once, right labels
    val = learner.validation_
    assert len(val["uniform"].z) == KW["n_val"] and len(val["band"].z) == KW["n_val_band"]
    rv = np.hypot(*val["uniform"].z.T)
    far = np.abs(rv - 1) > 1e-3
    assert np.array_equal(val["uniform"].y[far], (rv < 1)[far])
    assert np.median(np.abs(np.hypot(*val["band"].z.T) - 1)) < 0.05


def test_same_seed_same_data_other_seed_other_data(system, template, roa_run):
    learner0, _, hist0 = roa_run
    again = ActiveLearner(system, template, kind="roa", seed=0, **KW)  # no workdir this time
    again.run(label_budget=BUDGET, batch_size=BATCH)
    for k in ("z", "y", "source"):
        assert np.array_equal(again.data_[k], learner0.data_[k])
    other = ActiveLearner(system, template, kind="roa", seed=1, **KW)
    other.run(label_budget=BUDGET, batch_size=BATCH)
    n = min(len(other.data_["z"]), len(learner0.data_["z"]))
    assert not np.array_equal(other.data_["z"][:n], learner0.data_["z"][:n])


def test_max_rounds_stops(system, template):
    learner = ActiveLearner(system, template, kind="roa", seed=0, horizon=HORIZON, n_val=100, n_val_band=40,
                            pool_size=256)
    _, history = learner.run(label_budget=1000, batch_size=30, max_rounds=1)
    assert len(history.rounds) == 2 and history.stopped == "max_rounds = 1 reached"
    assert history.rounds[-1]["labels_used"] < 1000


def test_patience_stops(system, template):
    learner = ActiveLearner(system, template, kind="roa", seed=0, horizon=HORIZON, n_val=100, n_val_band=40,
                            pool_size=256, patience=0)
    _, history = learner.run(label_budget=1000, batch_size=30)
    assert len(history.rounds) == 1 and "did not improve" in history.stopped


@pytest.mark.parametrize("kwargs, match", [
    (dict(kind="forward"), "kind"),
    (dict(horizon=0.0), "horizon"),
    (dict(horizon=float("nan")), "horizon"),
    (dict(initial_fraction=1.0), "initial_fraction"),
    (dict(reverse_fraction=-0.1), "reverse_fraction"),
    (dict(acquisition="random"), "acquisition"),
    (dict(round_epochs=0), "round_epochs"),
    (dict(seed_every=0), "seed_every"),
    (dict(replay=0.0), "replay must be positive"),
    (dict(replay="2"), "replay must be a number"),
    (dict(reverse_options={"rtol": 1e-8, "n_samples": 5}), "reverse_options takes method, rtol and atol, got 'n_samples'"),
])
def test_bad_constructor_arguments(system, template, kwargs, match):
    with pytest.raises(ValueError, match=match):
        ActiveLearner(system, template, **kwargs)


@pytest.mark.parametrize("budget, batch, match", [(49, 10, "label_budget"), (100, 0, "batch_size")])
def test_bad_run_arguments(system, template, tmp_path, budget, batch, match):
    learner = ActiveLearner(system, template, kind="roa", workdir=tmp_path / "w", **KW)
    with pytest.raises(ValueError, match=match):
        learner.run(label_budget=budget, batch_size=batch)
    assert not (tmp_path / "w" / "state.json").exists()


def test_reverse_options_reach_the_reverse_runs(system, template, monkeypatch):
    """The reverse-time runs use the learner's ``reverse_options`` (and the default without them)."""
    import sampling.learner as mod

    seen = []
    real = mod.reverse_time_tlroa

    def spy(*args, **kwargs):
        seen.append({k: kwargs.get(k) for k in ("rtol", "atol", "method")})
        return real(*args, **kwargs)

    monkeypatch.setattr(mod, "reverse_time_tlroa", spy)
    for options in ({"rtol": 1e-7, "atol": 1e-8}, None):
        learner = ActiveLearner(system, template, kind="roa", seed=0, horizon=HORIZON, n_val=100, n_val_band=40,
                                pool_size=256, reverse_fraction=0.1, reverse_options=options)
        learner.run(label_budget=200, batch_size=50, max_rounds=1)
    assert seen and seen[0] == {"rtol": 1e-7, "atol": 1e-8, "method": None}
    assert seen[-1] == {"rtol": None, "atol": None, "method": None}  # reverse_time_tlroa's own 1e-10



def _pendulum():
    """A damped driven pendulum (damping 0.4, torque 0.8): it settles (22 % of the box, 15 % at theta*
    itself) or rotates for ever (torque / damping > 4 / pi)."""
    th0 = math.asin(0.8)
    f = lambda t, z: torch.stack([z[:, 1], -0.4 * z[:, 1] + 0.8 - torch.sin(z[:, 0])], 1)  # noqa: E731
    return ODESystem(f, 2, [th0, 0.0], [th0 - math.pi, -6.0], [th0 + math.pi, 6.0], periodic={0: 2 * math.pi})


@pytest.mark.parametrize("wrapped", [True, False])
def test_labels_modulo_the_period_give_a_model_periodic_in_the_angle(wrapped):
    pend = _pendulum()
    template = StabilitySurrogate(pend, hidden=(8, 8), n_members=2, epochs=3, out_of_domain="ignore")
    learner = ActiveLearner(pend, template, kind="roa", roa_horizon=60.0, horizon=1.0, seed=0, n_val=60,
                            n_val_band=20, pool_size=256, label_options={"modulo_period": wrapped, "orbit_exit": True})
    model, _ = learner.run(label_budget=120, batch_size=60, max_rounds=1)
    assert model.periodic_ == ({0: 2 * math.pi} if wrapped else {})
    assert template.periodic is None  # the user's template is left as it was


def test_replay_fits_the_rounds_on_new_points_and_a_sample_of_the_old(system, template, monkeypatch):
    """With replay = 1 the warm fit of round k sees the round's new points and as many earlier ones
    (all of them while there are fewer); round 0 and the last fit see all; the same seed, the same run."""
    seen = []
    real_fit = StabilitySurrogate.fit

    def recording(self, z, y, **options):
        seen.append(len(z))
        return real_fit(self, z, y, **options)

    monkeypatch.setattr(StabilitySurrogate, "fit", recording)
    runs = []
    for _ in range(2):
        seen.clear()
        learner = ActiveLearner(system, template, kind="roa", seed=0, replay=1.0, final_epochs=3, **KW)
        _, history = learner.run(label_budget=BUDGET, batch_size=BATCH)
        runs.append((list(seen), learner.data_["z"].copy()))
    n = [r["n_points"] for r in history.rounds]     # after each round (and the last fit's entry)
    fits = runs[0][0]
    assert fits[0] == n[0] and fits[-1] == n[-1] == len(runs[0][1])
    for k in range(1, len(fits) - 1):
        new = n[k] - n[k - 1]
        assert fits[k] == new + min(n[k - 1], new), (k, fits, n)
    assert any(fits[k] < n[k] for k in range(1, len(fits) - 1))
    assert runs[0][0] == runs[1][0] and np.array_equal(runs[0][1], runs[1][1])


def test_a_look_ahead_surrogate_learns_the_region_even_where_flows_blow_up(system, tmp_path):
    """The template's look ahead reaches every fit and query of the loop; outside the unit circle the
    flow blows up within the look ahead (r' = r (r^2 - 1)), which the model reads as far away."""
    template = StabilitySurrogate(system, lookahead=0.3, hidden=(16, 16), n_members=3, epochs=30, seed=0)
    learner = ActiveLearner(system, template, seed=0, workdir=tmp_path / "look", **KW)
    model, _ = learner.run(label_budget=BUDGET, batch_size=BATCH)
    assert model.lookahead_ == (0.3, 20)
    assert accuracy(model, tlroa_r2(HORIZON)) > 0.97
    again, _ = ActiveLearner(system, template, seed=0, workdir=tmp_path / "look", **KW).run(
        label_budget=BUDGET, batch_size=BATCH)  # resumed from its checkpoint, the look ahead with it
    np.testing.assert_array_equal(again.stable_proba(fresh_points(200)), model.stable_proba(fresh_points(200)))


def test_learner_reads_seed_uncertainty_at_each_runs_last_in_domain_sample(system, template):
    learner = ActiveLearner(system, template, kind="roa", horizon=3.0, seed=0)
    dirs = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    pts, end, rep = learner._reverse(dirs, n_samples=8)
    assert rep.shape == (3, 2) and np.isfinite(rep).all()
    # the representative is the run's in-domain sample farthest from the origin (largest s)
    for i in range(3):
        perp = np.abs(pts @ np.array([[0, -1], [1, 0]]) @ dirs[i])
        on_run = pts[(perp < 1e-9) & (pts @ dirs[i] > 0)]
        assert np.allclose(np.linalg.norm(rep[i]), np.linalg.norm(on_run, axis=1).max())
