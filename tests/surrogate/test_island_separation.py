"""The separation check follows the set: a curved filament joins, a true gap separates.

Closed-form sets on the plane x3 = 0 of the box [-2, 2]^2 x [-1, 1], gridded at 41 nodes per axis
(spacing h = 0.1, nodes on multiples of 0.1): a main disc about (-0.6, 0) of radius 0.35 and an
island disc about (0.6, 0) of radius 0.22.  In ``FILAMENT`` they are joined by a bent tube of
radius 0.02 (thinner than the grid) along the polyline (-0.3, 0.1), (0, 0.4), (0.4, 0): it holds
coarse nodes that are diagonal neighbours only, and the straight segment between the nearest
nodes of the two discs (along x2 = 0) crosses the unstable gap.  The stand-in surrogate sees the
two discs and misses the filament (as a smooth surrogate of a thin filament would); the oracle
is the exact set, with the filament.
"""

import numpy as np
import pytest

from surrogate import find_islands

LO, HI = np.array([-2.0, -2.0, -1.0]), np.array([2.0, 2.0, 1.0])
MAIN, ISLAND = (np.array([-0.6, 0.0]), 0.35), (np.array([0.6, 0.0]), 0.22)
BEND = np.array([[-0.3, 0.1], [0.0, 0.4], [0.4, 0.0]])
TUBE = 0.02


def _to_polyline(p: np.ndarray) -> np.ndarray:
    d = np.full(len(p), np.inf)
    for a, b in zip(BEND[:-1], BEND[1:]):
        t = np.clip(((p - a) @ (b - a)) / ((b - a) @ (b - a)), 0.0, 1.0)
        d = np.minimum(d, np.linalg.norm(p - (a + t[:, None] * (b - a)), axis=1))
    return d


def exact(z, filament: bool) -> np.ndarray:
    p = np.atleast_2d(np.asarray(z, dtype=np.float64))[:, :2]
    y = np.zeros(len(p), dtype=bool)
    for c, r in (MAIN, ISLAND):
        y |= np.linalg.norm(p - c, axis=1) < r
    if filament:
        y |= _to_polyline(p) < TUBE
    return y


class Exact:
    """A stand-in surrogate that knows the set."""

    lower_, upper_ = LO, HI
    names_, units_ = ("x1", "x2", "x3"), ("-", "-", "-")

    def __init__(self, filament: bool):
        self.filament = filament

    def predict(self, z):
        return exact(z, self.filament)


class Oracle:
    """The exact labels as a ``label_fn``, counting its calls."""

    def __init__(self, filament: bool):
        self.filament, self.calls = filament, []

    def __call__(self, z):
        self.calls.append(len(z))
        return exact(z, self.filament)


def test_the_filament_is_diagonal_only_and_misses_the_straight_segment():
    s = np.linspace(-2, 2, 41)
    g = np.stack(np.meshgrid(s, s, indexing="ij"), -1).reshape(-1, 2)
    on = g[_to_polyline(g) < TUBE]
    assert len(on) == 8  # (-0.3, 0.1) .. (0.4, 0.0), every step diagonal
    assert np.all(np.abs(np.diff(on[np.argsort(on[:, 0])], axis=0)) == pytest.approx(0.1))
    seg = np.c_[np.linspace(-0.25, 0.37, 50), np.zeros(50)]
    assert not exact(seg, True).any()  # the old straight-line test saw only the gap


def test_a_curved_filament_joins_the_island():
    oracle = Oracle(True)
    r = find_islands(Exact(False), [0, 0, 1], 0.0, resolution=41, label_fn=oracle, equilibrium=[-0.6, 0, 0])
    assert r.main is not None and r.n_islands == 1
    island = r.islands[0]
    assert island.n_agree == island.n_checked  # the oracle agrees that the island's nodes are stable ...
    assert island.separation == "joined" and island.confirmed is False  # ... but it is not apart
    assert "joined (finer grid)" in r.table() and not r.all_confirmed
    assert len(oracle.calls) == 3  # interior nodes, then one call per refinement level


def test_a_true_gap_is_separated_at_the_finest_resolution():
    r = find_islands(Exact(False), [0, 0, 1], 0.0, resolution=41, label_fn=Oracle(False),
                     equilibrium=[-0.6, 0, 0])
    assert r.n_islands == 1
    island = r.islands[0]
    assert island.separation == "separated" and island.separation_h == pytest.approx(0.1 / 4)
    assert island.confirmed and r.all_confirmed
    assert "apart, h=0.025" in r.table() and "1 island and 0 holes apart (separated at node spacing 0.025)" in r.table()
    d = r.to_dict()["components"][1]
    assert d["separation"] == "separated" and d["separation_h"] == pytest.approx(0.025)


def test_no_budget_no_verdict():
    r = find_islands(Exact(False), [0, 0, 1], 0.0, resolution=41, label_fn=Oracle(False),
                     equilibrium=[-0.6, 0, 0], max_refine_points=10)
    island = r.islands[0]
    assert island.separation == "undecided" and island.confirmed is False and island.separation_h is None
    assert "undecided" in r.table() and "1 undecided (#2)" in r.table()


def test_levels_that_disagree_give_undecided():
    # a filament seen at 2x (through the midpoints of its diagonal steps) but gone at 4x
    class Flicker(Oracle):
        def __call__(self, z):
            y = super().__call__(z)
            return y if len(self.calls) != 3 else exact(z, False)

    r = find_islands(Exact(False), [0, 0, 1], 0.0, resolution=41, label_fn=Flicker(True), equilibrium=[-0.6, 0, 0])
    assert r.islands[0].separation == "undecided"


def test_a_component_reaching_the_border_of_its_box_is_undecided():
    # the filament bends out of the refined box (its apex at x2 = 1.2) and comes back
    global BEND
    old, BEND = BEND, np.array([[-0.3, 0.1], [0.4, 0.8], [0.8, 1.2], [1.2, 0.8], [0.8, 0.4], [0.6, 0.15]])
    try:
        r = find_islands(Exact(False), [0, 0, 1], 0.0, resolution=41, label_fn=Oracle(True),
                         equilibrium=[-0.6, 0, 0])
    finally:
        BEND = old
    assert r.islands[0].separation == "undecided" and not r.islands[0].confirmed
