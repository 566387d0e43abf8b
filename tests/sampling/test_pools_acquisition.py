"""Candidate pools, batch acquisition, adaptive reverse-time seeds and test sets."""

import numpy as np
import pytest
from scipy.spatial.distance import cdist, pdist

from solvers import ODESystem
from surrogate import StabilitySurrogate
from sampling import evaluation
from sampling import (SurfaceSeeds, acquisition_scores, band_test_set, bisect_boundary, error_rates,
                      near_boundary, select_diverse, sobol_points, uniform_points, uniform_test_set)


LO, HI = np.array([-1.0, 0.0, 2.0]), np.array([1.0, 0.5, 5.0])


# ---------------------------------------------------------------------- pools
@pytest.mark.parametrize("n", [1, 100, 128])
def test_sobol_points_shape_box_and_seed(n):
    z = sobol_points(LO, HI, n, seed=3)
    assert z.shape == (n, 3)
    assert np.all(z >= LO) and np.all(z <= HI)
    np.testing.assert_array_equal(z, sobol_points(LO, HI, n, seed=3))
    if n > 1:
        assert not np.array_equal(z, sobol_points(LO, HI, n, seed=4))


def test_sobol_points_cover_the_box_evenly():
    z = sobol_points(LO, HI, 256, seed=0)
    u = (z - LO) / (HI - LO)
    for j in range(3):  # each tenth of each axis holds ~25.6 points (Sobol: very even)
        counts = np.histogram(u[:, j], bins=10, range=(0, 1))[0]
        assert counts.min() >= 20 and counts.max() <= 32
    assert sobol_points(LO, HI, 0).shape == (0, 3)


def test_uniform_points_and_bad_box():
    z = uniform_points(LO, HI, 50, np.random.default_rng(0))
    assert z.shape == (50, 3) and np.all(z >= LO) and np.all(z <= HI)
    with pytest.raises(ValueError, match="upper > lower"):
        sobol_points([0, 1], [1, 1], 4)
    with pytest.raises(ValueError):
        uniform_points([0, 0], [1, 1, 1], 4, np.random.default_rng(0))


def test_bisect_boundary_converges_on_threshold():
    calls = []

    def label_fn(z):
        calls.append(len(z))
        return z[:, 0] < 0.3

    ys = np.linspace(-1, 1, 7)
    a0 = np.stack([np.full(7, -0.5), ys], 1)
    b0 = np.stack([np.linspace(0.5, 1.5, 7), ys], 1)
    a, b = bisect_boundary(label_fn, a0, b0, steps=10)
    assert calls == [7] * 10
    assert np.all(label_fn(a)) and not np.any(label_fn(b))
    assert np.all(a[:, 0] <= 0.3) and np.all(b[:, 0] > 0.3)
    np.testing.assert_allclose(np.linalg.norm(b - a, axis=1), np.linalg.norm(b0 - a0, axis=1) * 2.0**-10)
    np.testing.assert_array_equal(a[:, 1], ys)  # stays on the segment
    np.testing.assert_array_equal(b[:, 1], ys)


class CircleModel:
    """A stand-in surrogate: P(stable) = sigmoid((R - |z|) / 0.05) on the box [-1, 1]^2."""

    R = 0.5
    lower_, upper_ = np.array([-1.0, -1.0]), np.array([1.0, 1.0])

    def stable_proba(self, z, out_of_domain=None):
        return 1 / (1 + np.exp(-(self.R - np.linalg.norm(z, axis=1)) / 0.05))


def test_near_boundary_points_hug_the_decision_boundary():
    pool = sobol_points([-1, -1], [1, 1], 1024, seed=0)
    z = near_boundary(CircleModel(), pool, 200, np.random.default_rng(0), spread=0.01)
    assert z.shape == (200, 2)
    assert np.all(z >= -1) and np.all(z <= 1)
    d = np.abs(np.linalg.norm(z, axis=1) - CircleModel.R)
    d_pool = np.abs(np.linalg.norm(pool, axis=1) - CircleModel.R)
    assert np.median(d) < 0.05 and d.max() < 0.15 and np.median(d_pool) > 0.2
    # they spread along the boundary, not around one spot
    ang = np.arctan2(z[:, 1], z[:, 0])
    assert np.histogram(ang, bins=8, range=(-np.pi, np.pi))[0].min() > 0
    # reproducible from the generator
    np.testing.assert_array_equal(z, near_boundary(CircleModel(), pool, 200, np.random.default_rng(0), spread=0.01))


def test_near_boundary_clips_to_the_box():
    pool = sobol_points([-1, -1], [1, 1], 256, seed=1)
    z = near_boundary(CircleModel(), pool, 300, np.random.default_rng(1), spread=0.5)
    assert np.all(z >= -1) and np.all(z <= 1)
    z = near_boundary(CircleModel(), pool, 50, np.random.default_rng(1), lower=[-0.2, -0.2], upper=[0.2, 0.2])
    assert np.all(np.abs(z) <= 0.2)
    assert near_boundary(CircleModel(), pool, 0, np.random.default_rng(1)).shape == (0, 2)


# ---------------------------------------------------------------------- acquisition
def peaked_scores(z, c=(0.3, -0.2)):
    return 1.0 - 0.05 * np.linalg.norm(z - np.asarray(c), axis=1)  # in [0.86, 1], highest at c


def test_select_diverse_distinct_indices_high_score_first():
    rng = np.random.default_rng(0)
    z = rng.uniform(-1, 1, (500, 2))
    s = peaked_scores(z)
    idx = select_diverse(z, s, 12, 0.3)
    assert idx.dtype.kind == "i" and len(idx) == 12 and len(set(idx.tolist())) == 12
    assert np.all((idx >= 0) & (idx < 500))
    assert idx[0] == np.argmax(s)
    # without exclusion the batch is the top-k by score, in order
    np.testing.assert_array_equal(select_diverse(z, s, 12, 0.0), np.argsort(-s)[:12])
    assert len(select_diverse(z[:5], s[:5], 12, 0.3)) == 5  # never more than the candidates
    assert len(select_diverse(z, s, 0, 0.3)) == 0


def test_select_diverse_respects_radius():
    rng = np.random.default_rng(1)
    z = rng.uniform(-1, 1, (2000, 2))
    s = peaked_scores(z)
    top = np.argsort(-s)[:8]
    assert pdist(z[top]).min() < 0.05  # plain top-k would clump
    idx = select_diverse(z, s, 8, 0.3)
    assert pdist(z[idx]).min() >= 0.3


def test_select_diverse_takes_one_of_a_high_scoring_clump():
    rng = np.random.default_rng(2)
    clump = rng.normal(0.0, 0.01, (50, 2))
    spread = rng.uniform(-1, 1, (200, 2))
    z = np.vstack([clump, spread])
    s = np.concatenate([np.ones(50), np.full(200, 0.8)])
    idx = select_diverse(z, s, 10, 0.2)
    assert np.sum(idx < 50) == 1 and idx[0] < 50


def test_select_diverse_keeps_away_from_avoid():
    rng = np.random.default_rng(3)
    z = rng.uniform(-1, 1, (2000, 2))
    s = np.where(z[:, 0] < 0, 1.0, 0.9)  # the labelled half scores higher
    gx, gy = np.meshgrid(np.linspace(-1, -0.05, 20), np.linspace(-1, 1, 40))
    avoid = np.stack([gx.ravel(), gy.ravel()], 1)
    idx = select_diverse(z, s, 6, 0.3, avoid=avoid)
    assert cdist(z[idx], avoid).min() >= 0.3
    assert np.all(z[idx, 0] > 0)
    # and without avoid the first picks go to the high-scoring half
    assert z[select_diverse(z, s, 1, 0.3)[0], 0] < 0


def test_acquisition_scores_peak_on_the_learned_boundary():
    def f(t, x):
        return -x

    system = ODESystem(f, 2, [0, 0], [-1, -1], [1, 1])
    z = np.random.default_rng(0).uniform(-1, 1, (600, 2))
    y = (z**2).sum(1) < 0.36
    model = StabilitySurrogate(system, hidden=(16, 16), n_members=3, epochs=40, seed=0).fit(z, y)
    phi = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    on = 0.6 * np.stack([np.cos(phi), np.sin(phi)], 1)
    centre = 0.05 * np.stack([np.cos(phi), np.sin(phi)], 1)
    corner = np.stack([np.full(40, 0.95), np.linspace(0.85, 0.95, 40)], 1)
    for kind in ("entropy", "mutual_information", "std"):
        s_on, s_c, s_k = (acquisition_scores(model, p, kind) for p in (on, centre, corner))
        assert s_on.shape == (40,) and s_on.dtype == np.float64 and np.all(s_on >= 0)
        assert np.median(s_on) > 3 * max(np.median(s_c), np.median(s_k)), kind
    np.testing.assert_allclose(acquisition_scores(model, on), model.uncertainty(on, kind="entropy"))


# ---------------------------------------------------------------------- seeding
def circle(angles):
    return np.stack([np.cos(angles), np.sin(angles)], 1)


def angle_of(v):
    return np.mod(np.arctan2(v[:, 1], v[:, 0]), 2 * np.pi)


def test_surface_seeds_fill_the_widest_gap_first():
    ang = np.arange(8) * np.pi / 4
    s = circle(ang)
    end = 2 * s
    end[3] += 10.0  # run 3 ends far from its neighbours: the boundary between them is covered thinly
    seeds = SurfaceSeeds(2, scale=[1.0, 1.0])
    seeds.add(s, end)
    assert len(seeds) == 8
    new = seeds.propose(2)
    assert new.shape == (2, 2)
    np.testing.assert_allclose(np.linalg.norm(new, axis=1), 1.0)
    np.testing.assert_allclose(np.sort(angle_of(new)), [2.5 * np.pi / 4, 3.5 * np.pi / 4], atol=1e-12)


def test_surface_seeds_failed_run_has_priority():
    ang = np.arange(8) * np.pi / 4
    s = circle(ang)
    end = 2 * s
    end[6] = np.nan  # no end point (the run failed)
    seeds = SurfaceSeeds(2, scale=[1.0, 1.0])
    seeds.add(s, end)
    np.testing.assert_allclose(np.sort(angle_of(seeds.propose(2))), [5.5 * np.pi / 4, 6.5 * np.pi / 4], atol=1e-12)


def test_surface_seeds_uncertainty_has_priority():
    ang = np.arange(8) * np.pi / 4
    s = circle(ang)
    seeds = SurfaceSeeds(2, scale=[1.0, 1.0])
    seeds.add(s, 2 * s)
    unc = np.zeros(8)
    unc[1] = 1.0
    seeds.set_uncertainty(unc)
    np.testing.assert_allclose(np.sort(angle_of(seeds.propose(2))), [0.5 * np.pi / 4, 1.5 * np.pi / 4], atol=1e-12)


def test_surface_seeds_propose_new_unit_vectors_between_neighbours_3d():
    rng = np.random.default_rng(0)
    s = rng.normal(size=(20, 3))
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    end = rng.normal(size=(20, 3))
    seeds = SurfaceSeeds(3, scale=[1.0, 2.0, 3.0])
    seeds.add(s, end)
    new = seeds.propose(6)
    assert new.shape == (6, 3)
    np.testing.assert_allclose(np.linalg.norm(new, axis=1), 1.0)
    assert cdist(new, s).min() > 1e-3 and pdist(new).min() > 1e-3  # new and distinct
    # each is the normalised midpoint of two neighbouring starts
    pairs, _ = seeds.pair_scores()
    mids = s[pairs[:, 0]] + s[pairs[:, 1]]
    mids /= np.linalg.norm(mids, axis=1, keepdims=True)
    assert cdist(new, mids).min(1).max() < 1e-12
    nearest = np.sort(cdist(new, s), axis=1)
    assert np.all(nearest[:, 0] < 1.0)  # half-way between close neighbours, not across the sphere


def test_surface_seeds_degenerate_cases():
    seeds = SurfaceSeeds(2, scale=[1.0, 1.0])
    assert seeds.propose(3).shape == (0, 2)
    seeds.add(circle(np.array([0.0])), np.zeros((1, 2)))
    assert seeds.propose(3).shape == (0, 2)  # one run: no pair
    seeds.add(circle(np.array([1.0])), np.ones((1, 2)))
    assert seeds.propose(0).shape == (0, 2)
    np.testing.assert_allclose(angle_of(seeds.propose(5)), [0.5])  # the only pair


# ---------------------------------------------------------------------- evaluation
CENTRE, RADIUS = np.array([0.5, 0.5]), 0.3  # an ellipse in the box below, a circle in scaled units
BLO, BHI = np.array([0.0, -1.0]), np.array([4.0, 1.0])


def scaled(z):
    return (np.asarray(z) - BLO) / (BHI - BLO)


def ellipse_label(z):
    return np.linalg.norm(scaled(z) - CENTRE, axis=1) < RADIUS


def test_band_test_set_lies_near_the_boundary():
    calls = []

    def label_fn(z):
        calls.append(len(z))
        return ellipse_label(z)

    width, steps = 0.01, 12
    ts = band_test_set(label_fn, BLO, BHI, 400, np.random.default_rng(0), width=width, steps=steps)
    assert isinstance(ts, evaluation.TestSet) and ts.kind == "band" and ts.width == width
    assert ts.z.shape == (400, 2) and ts.y.shape == (400,) and ts.y.dtype == bool
    assert np.all(ts.z >= BLO) and np.all(ts.z <= BHI)
    dist = np.abs(np.linalg.norm(scaled(ts.z) - CENTRE, axis=1) - RADIUS)
    assert dist.max() <= width + np.sqrt(2) * 2.0**-steps + 1e-12
    assert np.mean(dist < width / 2) > 0.3  # spread across the band, not only at its edges
    np.testing.assert_array_equal(ts.y, ellipse_label(ts.z))
    assert 0.3 < ts.y.mean() < 0.7
    assert ts.labels_used == sum(calls)  # every solver label is counted
    assert len(calls) == steps + 2
    assert ts.crossings == 100  # n // 4 bisected pairs: the first call's 2,000 seeds have enough stable ones
    few = band_test_set(label_fn, BLO, BHI, 400, np.random.default_rng(0), width=width, steps=steps, n_seed=60)
    n_stable_seeds = int(ellipse_label(uniform_points(BLO, BHI, 60, np.random.default_rng(0))).sum())
    assert few.crossings == n_stable_seeds < 100  # as many as the seeds hold stable points


def test_a_band_spreads_around_as_many_distinct_crossings_as_asked_with_given_stable_states():
    """Where uniform seeds hold few stable points, given stable states (as reverse-time runs give them)
    make the crossings: each from a stable end of its own, the ends the label calls unstable left out,
    every label counted."""
    small = 0.05  # a small stable set: a disc of radius 0.05 (scaled) holds ~1 % of the box
    centre = np.array([0.3, 0.6])

    def label_fn(z):
        return np.linalg.norm(scaled(z) - centre, axis=1) < small

    rng = np.random.default_rng(3)
    ang = rng.uniform(0, 2 * np.pi, 300)
    inside = centre + 0.9 * small * np.sqrt(rng.uniform(0, 1, 300))[:, None] * np.c_[np.cos(ang), np.sin(ang)]
    stable = BLO + inside * (BHI - BLO)
    stable[:20] = BLO + (centre + 0.3) * (BHI - BLO)  # 20 of them unstable: left out
    alone = band_test_set(label_fn, BLO, BHI, 400, np.random.default_rng(0), n_seed=2000, crossings=250)
    got = band_test_set(label_fn, BLO, BHI, 400, np.random.default_rng(0), n_seed=2000, stable=stable, crossings=250)
    assert alone.crossings < 50 and got.crossings == 250
    assert got.labels_used == alone.labels_used + len(stable) + 12 * (got.crossings - alone.crossings)
    dist = np.abs(np.linalg.norm(scaled(got.z) - centre, axis=1) - small)
    assert dist.max() <= 0.02 + np.sqrt(2) * 2.0**-12 + 1e-12 and 0.3 < got.y.mean() < 0.7
    every = band_test_set(label_fn, BLO, BHI, 400, np.random.default_rng(0), n_seed=2000, stable=stable,
                          crossings=10_000)
    assert every.crossings == alone.crossings + len(stable) - 20  # no stable end twice


def test_reverse_time_ends_are_stable_states_in_the_box_one_per_run(seed_system):
    from solvers import label, lyapunov_ellipsoid

    ell = lyapunov_ellipsoid(seed_system)
    ends = evaluation.reverse_time_ends(seed_system, ell, 2.25, 40, np.random.default_rng(0))
    assert 30 <= len(ends) <= 40 and ends.shape[1] == 4
    assert np.all(ends >= seed_system.lower) and np.all(ends <= seed_system.upper)
    assert label(seed_system, ends, 2.25).all()
    assert np.linalg.norm(ends - seed_system.z0, axis=1).min() > 0.1  # far back along each run, not at A_ini
    again = evaluation.reverse_time_ends(seed_system, ell, 2.25, 40, np.random.default_rng(1))
    assert not np.isin(ends, again).all(1).any()  # another stream: other runs


def test_band_test_set_needs_both_classes():
    with pytest.raises(ValueError, match="all of one class"):
        band_test_set(lambda z: np.ones(len(z), bool), BLO, BHI, 10, np.random.default_rng(0), n_seed=50)


def test_uniform_test_set():
    ts = uniform_test_set(ellipse_label, BLO, BHI, 300, np.random.default_rng(0))
    assert ts.kind == "uniform" and ts.labels_used == 300 and ts.width == 0.0
    assert np.all(ts.z >= BLO) and np.all(ts.z <= BHI)
    np.testing.assert_array_equal(ts.y, ellipse_label(ts.z))


def test_error_rates_hand_made():
    y = np.array([1, 1, 1, 0, 0, 0, 0, 0], bool)
    pred = np.array([1, 0, 1, 1, 0, 0, 1, 0], bool)  # one false-unstable, two false-stable
    r = error_rates(pred, y)
    assert r == {"accuracy": 5 / 8, "false_stable_rate": 2 / 5, "false_unstable_rate": 1 / 3, "n": 8}
    r = error_rates([True, True], [True, True])
    assert r["accuracy"] == 1.0 and r["false_stable_rate"] == 0.0 and r["false_unstable_rate"] == 0.0
    r = error_rates([True, False], [False, True])
    assert r["accuracy"] == 0.0 and r["false_stable_rate"] == 1.0 and r["false_unstable_rate"] == 1.0
    r = error_rates(np.zeros(0, bool), np.zeros(0, bool))
    assert np.isnan(r["accuracy"]) and r["n"] == 0


@pytest.mark.parametrize("which", ["seed_system", "post_fault"])
def test_the_candidates_tolerance_moves_the_reverse_time_ends_by_far_less_than_the_box(which, request):
    """Reverse runs at :data:`CANDIDATE_RTOL` (the screens' bands) end on as many runs as at 1e-8, their states
    within a small share of the box (steady plant, and the staged post-fault plant, whose runs start at
    each grid time); the default stays 1e-8."""
    from solvers import lyapunov_ellipsoid

    system = request.getfixturevalue(which)
    ell = lyapunov_ellipsoid(system)
    tight = evaluation.reverse_time_ends(system, ell, 2.25, 60, np.random.default_rng(4))
    again = evaluation.reverse_time_ends(system, ell, 2.25, 60, np.random.default_rng(4), rtol=1e-8, atol=1e-8)
    loose = evaluation.reverse_time_ends(system, ell, 2.25, 60, np.random.default_rng(4), rtol=evaluation.CANDIDATE_RTOL)
    np.testing.assert_array_equal(tight, again)
    assert evaluation.CANDIDATE_RTOL > 1e-8 and loose.shape == tight.shape and len(tight) >= 40
    moved = np.abs(loose - tight) / (system.upper - system.lower)
    assert 0 < moved.max() < 5e-3
