"""Islands and holes on slices of a region of attraction known in closed form.

The test system is the unit ball of ``du/dt = -u (1 - |u|^2)`` (its region of attraction is the
open unit ball) bent by the triangular diffeomorphism ``x = Phi(u) = (u1, u2, u3 + A q(u1, u2))``
with ``q = u1^2 + u2^2`` (a cup) or ``q = u1^2 - u2^2`` (a saddle); ``Phi^{-1}(x) = (x1, x2,
x3 - A q(x1, x2))``, so the region of attraction in x is ``x1^2 + x2^2 + (x3 - A q)^2 < 1``.

On the plane ``x3 = C`` with ``s = x1^2 + x2^2``:
- cup, C = 1.5: ``4 s^2 - 5 s + 1.25 < 0``, a ring ``s in ((5 - sqrt 5)/8, (5 + sqrt 5)/8)``;
- saddle, C = 1.5: two lobes around ``x1 = +-0.8`` (``x1 = 0`` is unstable for every x2);
- cup, C = 0: the disc ``s + 4 s^2 < 1``, holding the equilibrium.
"""

import json

import numpy as np
import pytest
import torch

from solvers import ODESystem, label, labeller
from surrogate import SliceReport, StabilitySurrogate, find_islands, find_islands_2d, find_islands_through

A = 2.0
LO, HI = [-1.5, -1.5, -3.5], [1.5, 1.5, 3.5]
RING = ((5 - np.sqrt(5)) / 8, (5 + np.sqrt(5)) / 8)  # s range of the cup's ring at x3 = 1.5


def bent_system(sign: float) -> ODESystem:
    def f(t, x):
        u = torch.stack([x[:, 0], x[:, 1], x[:, 2] - A * (x[:, 0] ** 2 + sign * x[:, 1] ** 2)], 1)
        du = -u * (1 - (u**2).sum(1, keepdim=True))
        dx3 = du[:, 2] + 2 * A * (x[:, 0] * du[:, 0] + sign * x[:, 1] * du[:, 1])  # DPhi(u) du/dt
        return torch.stack([du[:, 0], du[:, 1], dx3], 1)

    return ODESystem(f, 3, [0, 0, 0], LO, HI, names=["x1", "x2", "x3"], units=["rad", "rad", "rad/s"],
                     name="cup" if sign > 0 else "saddle")


def exact(z, sign: float) -> np.ndarray:
    z = np.atleast_2d(np.asarray(z, dtype=np.float64))
    u3 = z[:, 2] - A * (z[:, 0] ** 2 + sign * z[:, 1] ** 2)
    return z[:, 0] ** 2 + z[:, 1] ** 2 + u3**2 < 1


class ExactModel:
    """A stand-in surrogate that knows the closed form (and may carry planted artefacts)."""

    def __init__(self, sign, system=None, fake_stable=None, fake_unstable=None, fake_cut=None):
        self.sign, self.system = sign, system
        self.fake_cut = fake_cut  # half-width of a slab |x1| < w called unstable
        self.lower_, self.upper_ = np.array(LO, float), np.array(HI, float)
        self.names_, self.units_ = ("x1", "x2", "x3"), ("rad", "rad", "rad/s")
        self.metadata_ = {"kind": "roa", "horizon": 10.0}
        if system is not None:  # what a saved model records about its system
            self.metadata_["system"] = {"fingerprint": system.fingerprint, "describe": system.describe()}
        self.fake_stable, self.fake_unstable = fake_stable, fake_unstable

    def stable_proba(self, z):
        z = np.atleast_2d(z)
        y = exact(z, self.sign)
        for (c, r), value in ((self.fake_stable or (None, 0), True), (self.fake_unstable or (None, 0), False)):
            if c is not None:
                y = np.where(np.linalg.norm(z - c, axis=1) < r, value, y)
        if self.fake_cut is not None:
            y = np.where(np.abs(z[:, 0]) < self.fake_cut, False, y)
        return y.astype(float)

    def predict(self, z):
        return self.stable_proba(z) >= 0.5

    def uncertainty(self, z):
        return np.full(len(np.atleast_2d(z)), 0.01)


def check(system):
    """The solver labels the models here were trained on (the region of attraction, 10 s)."""
    return labeller(system, kind="roa", horizon=10.0)


@pytest.fixture(scope="module")
def cup():
    return bent_system(1.0)


@pytest.fixture(scope="module")
def saddle():
    return bent_system(-1.0)


def test_solver_labels_agree_with_the_closed_form(cup, saddle):
    rng = np.random.default_rng(0)
    for system, sign in ((cup, 1.0), (saddle, -1.0)):
        d = rng.normal(size=(16, 3))
        r = np.r_[rng.uniform(0.1, 0.9, 8), rng.uniform(1.1, 1.4, 8)]  # |u|, away from |u| = 1
        u = d / np.linalg.norm(d, axis=1, keepdims=True) * r[:, None]
        z = u.copy()
        z[:, 2] += A * (u[:, 0] ** 2 + sign * u[:, 1] ** 2)  # x = Phi(u)
        y = exact(z, sign)
        np.testing.assert_array_equal(y, r < 1)
        np.testing.assert_array_equal(label(system, z, kind="roa"), y)


# ---------------------------------------------------------------------- exact stand-in: the geometry
def test_ring_is_one_component_with_one_hole(cup):
    r = find_islands(ExactModel(1.0, cup), [0, 0, 1], 1.5, label_fn=check(cup))
    assert isinstance(r, SliceReport)
    assert (r.n_stable_components, r.n_holes) == (1, 1)
    ring, hole = r.stable_components[0], r.holes[0]
    assert ring.role == "island"  # the equilibrium projects into the hole, not onto the ring
    assert r.main is None and r.equilibrium_distance == pytest.approx(1.5)
    assert ring.volume == pytest.approx(np.pi * (RING[1] - RING[0]), rel=0.02)
    assert hole.volume == pytest.approx(np.pi * RING[0], rel=0.02)
    np.testing.assert_allclose(hole.centroid, [0, 0, 1.5], atol=1e-9)
    np.testing.assert_allclose(ring.bbox_upper[:2], np.sqrt(RING[1]), atol=0.02)
    assert ring.mean_uncertainty == pytest.approx(0.01)
    assert r.verified and r.all_confirmed and r.kind == "roa" and r.horizon == 10.0
    assert (ring.n_agree, ring.n_checked, hole.n_agree, hole.n_checked) == (5, 5, 5, 5)
    s = (ring.checked_z[:, :2] ** 2).sum(1)
    assert np.all((s > RING[0]) & (s < RING[1]))  # verification nodes lie inside the ring


def test_saddle_gives_two_islands(saddle):
    r = find_islands(ExactModel(-1.0, saddle), [0, 0, 1], 1.5, label_fn=check(saddle))
    assert (r.n_stable_components, r.n_islands, r.n_holes) == (2, 2, 0)
    assert r.all_confirmed
    xs = sorted(c.centroid[0] for c in r.islands)
    assert xs[0] < -0.6 and xs[1] > 0.6
    assert r.islands[0].n_cells == r.islands[1].n_cells  # mirror images


def test_slice_through_the_middle_is_one_component_without_holes(cup):
    r = find_islands(ExactModel(1.0, cup), [0, 0, 1], 0.0, label_fn=check(cup))
    assert (r.n_stable_components, r.n_islands, r.n_holes) == (1, 0, 0)
    assert r.main is r.components[0] and r.main.confirmed and not r.main.touches_edge
    s_max = (-1 + np.sqrt(17)) / 8
    assert r.main.volume == pytest.approx(np.pi * s_max, rel=0.02)


@pytest.mark.parametrize("connectivity", ["face", "full"])
def test_counts_do_not_depend_on_connectivity_or_a_tilt(connectivity):
    ring = find_islands(ExactModel(1.0), [0.15, 0.0, 1.0], 1.5, verify=False, connectivity=connectivity)
    assert (ring.n_stable_components, ring.n_holes) == (1, 1)
    lobes = find_islands(ExactModel(-1.0), [0.0, 0.1, 1.0], 1.5, verify=False, connectivity=connectivity)
    assert (lobes.n_islands, lobes.n_holes) == (2, 0)
    assert ring.all_confirmed is None and ring.components[0].confirmed is None


def test_planted_artefacts_are_reported_as_rejected_not_as_islands(cup):
    """A stable blob far outside the region and an unstable blob inside the disc: surrogate errors."""
    model = ExactModel(1.0, cup, fake_stable=(np.array([1.2, 1.2, 0.0]), 0.2),
                       fake_unstable=(np.array([0.2, 0.2, 0.0]), 0.15))
    r = find_islands(model, [0, 0, 1], 0.0, label_fn=check(cup))
    assert r.n_stable_components == 2 and (r.n_islands, r.n_holes) == (0, 0)
    assert r.main.confirmed and r.main.verdict == "confirmed"
    blob, hole = r.rejected
    assert (blob.cls, blob.n_agree, blob.verdict) == ("stable", 0, "rejected")
    assert (hole.cls, hole.n_agree, hole.verdict) == ("unstable", 0, "rejected")
    assert r.all_confirmed is False
    k = r.counts()
    assert (k["confirmed_components"], k["confirmed_islands"], k["confirmed_holes"], k["rejected"]) == (1, 0, 0, 2)
    assert (k["islands"], k["holes"]) == (1, 1)   # what the surrogate alone shows
    text = r.table()
    assert "rejected (error)" in text and " island " not in text
    assert r.summary().startswith("summary: the solver (roa, horizon 10 s) confirms 1 stable component, 0 islands and "
                                  "0 holes apart; the surrogate's other fragments: 2 rejected (surrogate errors) (#2, #3)")
    assert [c["role"] for c in r.to_dict()["components"]] == ["main", "rejected", "rejected"]


def test_a_single_wrong_cell_is_rejected_not_an_island(cup):
    """A stand-in that is the closed form except on one grid cell far outside the region."""
    r0 = find_islands(ExactModel(1.0, cup), [0, 0, 1], 0.0, resolution=41, label_fn=check(cup))
    cell = r0.grid.z[np.argmin(np.linalg.norm(r0.grid.z - [1.3, -1.3, 0.0], axis=1))]
    r = find_islands(ExactModel(1.0, cup, fake_stable=(cell, 1e-9)), [0, 0, 1], 0.0, resolution=41,
                     label_fn=check(cup))
    assert r.n_stable_components == 2 and r.n_islands == 0 and len(r.rejected) == 1
    assert r.rejected[0].n_cells == 1 and r.counts()["confirmed_components"] == 1


def test_a_region_cut_in_two_by_the_model_is_not_reported_as_two_islands(cup):
    # the model calls a thin slab |x1| < 0.06 unstable, splitting the true disc in two halves;
    # both halves are truly stable, but the solver finds the gap between them stable too
    r = find_islands(ExactModel(1.0, cup, fake_cut=0.06), [0, 0, 1], 0.0, label_fn=check(cup))
    assert (r.n_stable_components, r.n_islands) == (2, 2)
    assert all(c.n_agree == c.n_checked for c in r.islands)  # each half is stable ...
    ref, other = r.islands  # the equilibrium lies in the cut: the larger half is the reference
    assert ref.separation is None and ref.confirmed
    assert other.separation == "joined" and other.confirmed is False  # ... but joined to the other
    assert "joined (finer grid)" in r.table() and not r.all_confirmed and other.verdict == "joined"
    assert "1 joined to a neighbour on a finer grid (#2)" in r.summary()
    assert r.counts()["confirmed_components"] == 1 and r.counts()["confirmed_islands"] == 0
    assert [c["separation"] for c in r.to_dict()["components"][:2]] == [None, "joined"]


def test_truly_separate_islands_and_holes_are_separated(cup, saddle):
    lobes = find_islands(ExactModel(-1.0, saddle), [0, 0, 1], 1.5, label_fn=check(saddle))
    assert [c.separation for c in lobes.islands] == [None, "separated"]  # the first is the reference
    assert lobes.islands[1].separation_h == pytest.approx(lobes.grid.spacing.max() / 4)
    assert lobes.all_confirmed
    ring = find_islands(ExactModel(1.0, cup), [0, 0, 1], 1.5, label_fn=check(cup))
    assert ring.holes[0].separation == "separated" and ring.holes[0].confirmed
    assert ring.stable_components[0].separation is None  # a single stable component: nothing to join


def test_holes_in_three_dimensional_cross_sections():
    """A 4-D spherical shell cut by z4 = 0: a 3-D shell whose cavity is a hole."""

    class Shell:
        lower_, upper_ = -np.ones(4), np.ones(4)
        names_, units_ = ("a", "b", "c", "d"), ("-",) * 4

        def predict(self, z):
            r = np.linalg.norm(np.atleast_2d(z), axis=1)
            return (r > 0.45) & (r < 0.85)

    r = find_islands(Shell(), [0, 0, 0, 1], 0.0, resolution=31, verify=False, equilibrium=np.zeros(4))
    assert r.grid.shape == (31, 31, 31)
    assert (r.n_stable_components, r.n_holes) == (1, 1)
    assert r.holes[0].volume == pytest.approx(4 / 3 * np.pi * 0.45**3, rel=0.15)
    assert np.isnan(r.components[0].mean_uncertainty)


def test_plane_through_the_equilibrium(cup):
    model = ExactModel(1.0, cup)
    r = find_islands_2d(model, None, 0, 2, n_verify=3, label_fn=check(cup))
    assert (r.n_stable_components, r.n_islands, r.n_holes) == (1, 0, 0)
    assert r.main.n_checked == 3 and r.main.confirmed
    np.testing.assert_allclose(r.grid.z[:, 1], 0.0)
    ring = find_islands_2d(model, [0, 0, 1.5], 0, [0, 1, 0], verify=False)
    assert (ring.n_stable_components, ring.n_holes) == (1, 1)


def test_slice_through_a_point_in_every_direction_is_the_whole_space(cup):
    """A 3-D slice through the equilibrium of a 3-D system spans the space: one component, no hole."""
    model = ExactModel(1.0, cup)
    r = find_islands_through(model, None, (0, 1, 2), resolution=25, n_verify=3, label_fn=check(cup))
    assert r.grid.shape == (25, 25, 25)
    assert (r.n_stable_components, r.n_islands, r.n_holes) == (1, 0, 0) and r.main.confirmed
    # the same slice by the hyperplane-free route agrees with the 2-D one on its sub-plane
    flat = find_islands_through(model, [0, 0, 1.5], (0, 1), verify=False)
    ring = find_islands_2d(model, [0, 0, 1.5], 0, 1, verify=False)
    assert flat.grid.z.shape == ring.grid.z.shape and np.array_equal(flat.grid.z, ring.grid.z)
    assert (flat.n_stable_components, flat.n_holes) == (1, 1)


def test_report_table_and_dict(cup):
    r = find_islands(ExactModel(1.0, cup), [0, 0, 1], 1.5, resolution=101, label_fn=check(cup))
    text = r.table()
    assert "island" in text and "hole" in text and "x1 in [" in text
    assert "confirms 1 stable component, 0 islands and 1 hole apart" in text
    d = json.loads(json.dumps(r.to_dict()))
    assert d["n_holes"] == 1 and d["n_stable_components"] == 1 and d["slice"]["shape"] == [101, 101]
    assert d["components"][1]["role"] == "hole" and d["components"][1]["confirmed"] is True
    assert d["all_confirmed"] is True


def test_bad_input(cup, saddle):
    model = ExactModel(1.0)
    with pytest.raises(ValueError, match="verify=True needs the system"):
        find_islands(model, [0, 0, 1], 1.5)
    with pytest.raises(ValueError, match="connectivity"):
        find_islands(model, [0, 0, 1], 1.5, verify=False, connectivity="diagonal")
    with pytest.raises(ValueError, match="n_verify"):
        find_islands(model, [0, 0, 1], 1.5, verify=False, n_verify=0)
    with pytest.raises(ValueError, match="misses the domain box"):
        find_islands(model, [0, 0, 1], 9.0, verify=False)
    with pytest.raises(ValueError, match="3 entries"):
        find_islands(model, [1, 1, 1, 1], 0.0, verify=False)
    with pytest.raises(ValueError, match="fitted surrogate"):
        find_islands(object(), [0, 0, 1], 0.0, verify=False)
    with pytest.raises(ValueError, match="point is required"):
        find_islands_2d(model, None, 0, 1, verify=False)
    surrogate = StabilitySurrogate(cup, hidden=(4,), n_members=1, epochs=1)
    z = np.random.default_rng(0).uniform(LO, HI, (64, 3))
    surrogate.fit(z, exact(z, 1.0))
    with pytest.raises(ValueError, match="fingerprint"):
        find_islands(surrogate, [0, 0, 1], 0.0, label_fn=check(saddle))


# ---------------------------------------------------------------------- a trained surrogate
def _training_data(sign, n, seed):
    rng = np.random.default_rng(seed)
    z = rng.uniform(LO, HI, (2 * n, 3))
    z[n : n + n // 2, 2] = rng.uniform(1.2, 1.8, n // 2)  # more points near the slices under test
    z[n + n // 2 :, 2] = rng.uniform(-0.3, 0.3, n - n // 2)
    return z, exact(z, sign)


@pytest.fixture(scope="module")
def trained():
    models = {}
    for sign in (1.0, -1.0):
        system = bent_system(sign)
        z, y = _training_data(sign, 1500, 0)
        models[sign] = StabilitySurrogate(
            system, kind="roa", horizon=10.0, n_members=3, hidden=(32, 32), epochs=60, seed=0
        ).fit(z, y)
    return models


def test_trained_surrogate_is_accurate(trained):
    for sign, model in trained.items():
        z, y = _training_data(sign, 2000, 1)
        assert model.score(z, y) > 0.98


def test_trained_surrogate_finds_the_ring_the_islands_and_the_disc(trained):
    ring = find_islands(trained[1.0], [0, 0, 1], 1.5, label_fn=check(trained[1.0].system))
    assert (ring.n_stable_components, ring.n_holes) == (1, 1) and ring.all_confirmed
    assert ring.components[0].volume == pytest.approx(np.pi * (RING[1] - RING[0]), rel=0.1)
    lobes = find_islands(trained[-1.0], [0, 0, 1], 1.5, label_fn=check(trained[-1.0].system))
    assert (lobes.n_stable_components, lobes.n_islands, lobes.n_holes) == (2, 2, 0) and lobes.all_confirmed
    disc = find_islands(trained[1.0], [0, 0, 1], 0.0, label_fn=check(trained[1.0].system))
    assert (disc.n_stable_components, disc.n_islands, disc.n_holes) == (1, 0, 0) and disc.all_confirmed
    assert disc.threshold == 0.5 and disc.fingerprint == trained[1.0].system.fingerprint


@pytest.mark.parametrize("sign, intercept, want", [
    (1.0, 1.5, (1, 0, 1)),     # the ring around its hole
    (-1.0, 1.5, (2, 1, 0)),    # two lobes: one is the reference, the other an island apart from it
    (1.0, 0.0, (1, 0, 0)),     # the disc holding the equilibrium
])
def test_confirmed_counts_equal_the_true_counts(cup, saddle, sign, intercept, want):
    system = cup if sign > 0 else saddle
    r = find_islands(ExactModel(sign, system), [0, 0, 1], intercept, label_fn=check(system))
    k = r.counts()
    assert (k["confirmed_components"], k["confirmed_islands"], k["confirmed_holes"]) == want
    assert (k["joined"], k["rejected"], k["undecided"]) == (0, 0, 0)
    assert f"confirms {want[0]} stable component" in r.summary()
    if r.main is None:   # the ring: the equilibrium projects into the hole
        assert "an island here is any stable component apart from the largest" in r.table()


def test_summary_without_the_solver_says_nothing_was_checked(cup):
    r = find_islands_through(ExactModel(1.0, cup), [0, 0, 1.5], (0, 1), verify=False)
    assert r.summary() == "summary: not checked with the solver; the surrogate shows 1 stable component, 0 islands, 1 hole"
    assert all(v is None for key, v in r.counts().items() if key.startswith("confirmed"))


def test_the_figure_leads_with_the_solvers_picture(cup):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from surrogate.plots import plot_slice

    model = ExactModel(1.0, cup, fake_stable=(np.array([1.2, 1.2, 0.0]), 0.2))
    r = find_islands(model, [0, 0, 1], 0.0, resolution=61, label_fn=check(cup))
    fig = plot_slice(r)
    title = fig.get_suptitle()
    assert "solver confirms 1 stable component(s), 0 island(s) and 0 hole(s) apart; surrogate fragments: 1 rejected" in title
    legend = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    assert any(t.startswith("main") for t in legend) and any(t.startswith("rejected (surrogate error)") for t in legend)
    assert not any(t.startswith("island") for t in legend)
    plt.close(fig)
