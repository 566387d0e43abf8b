"""solvers.faults.guided: edges given as plain numbers, confirmed by post-fault simulations alone.

The disc scenario (as in tests/solvers/faults/test_clearing.py): the fault-on state circles (1, 0) once a
second from the origin, the post-fault region of attraction is the unit disc, so the stable
clearing windows are [0, 1/6] and [5/6, 7/6] s.
"""

import math

import pytest
import torch

from solvers import ODESystem
from solvers.faults.scenario import FaultScenario
from solvers.faults.guided import confirm_edges


def disc_scenario(start=None) -> FaultScenario:
    w = 2 * math.pi
    fo = ODESystem(lambda t, z: torch.stack([-w * z[:, 1], w * (z[:, 0] - 1.0)], 1), 2, [0.0, 0.0], [-3, -3], [3, 3],
                   fixed_point=False)
    pf = ODESystem(lambda t, z: -z * (1.0 - (z * z).sum(1, keepdim=True)), 2, [0.0, 0.0], [-2, -2], [2, 2])
    return FaultScenario(fo, pf, start=start, name="disc")


def test_edges_off_by_a_few_ms_are_walked_to_the_true_ones():
    edges = [(1 / 6 + 0.003, "exit"), (5 / 6 - 0.002, "entry"), (7 / 6 + 0.001, "exit")]
    g = confirm_edges(disc_scenario(), edges, 1.25, True, False, rtol=1e-9, atol=1e-9)
    assert [k for _, _, k in g.brackets] == ["exit", "entry", "exit"]
    for (s, u, _), want in zip(g.brackets, (1 / 6, 5 / 6, 7 / 6)):
        assert abs(s - u) <= 1e-4 + 1e-12 and min(s, u) - 1e-12 <= want <= max(s, u) + 1e-12
    assert g.cct == pytest.approx(1 / 6, abs=1e-4)
    assert len(g.windows) == 2 and g.windows[1][0] == pytest.approx(5 / 6, abs=1e-4)


@pytest.mark.parametrize("stable, windows, cct", [(True, [(0.0, 0.1)], None), (False, [], 0.0)])
def test_no_edge_takes_no_simulation(stable, windows, cct):
    g = confirm_edges(disc_scenario(), [], 0.1, stable, stable)
    assert (g.windows, g.cct, g.n_simulations, g.brackets) == (windows, cct, 0, [])
