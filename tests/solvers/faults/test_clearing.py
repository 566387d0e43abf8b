"""Ground-truth clearing windows on systems with known answers."""

import math

import numpy as np
import pytest
import torch

from solvers import ODESystem
from solvers.plant.case import CaseError, seed_case
from solvers.faults.clearing import clearing_windows, refine_edges, windows_from
from solvers.faults.scenario import FaultScenario

OMEGA = 2 * math.pi


def disc_scenario() -> FaultScenario:
    """Fault-on: a circle of radius 1 about (1, 0) through the origin; post-fault RoA: the unit disc.

    |z(t)| = 2 |sin(pi t)|, so the trajectory leaves the disc at 1/6 s, comes back at 5/6 s and
    leaves again at 7/6 s: stable windows [0, 1/6] and [5/6, 7/6].
    """
    def fault_on(t, z):
        return torch.stack([-OMEGA * z[:, 1], OMEGA * (z[:, 0] - 1.0)], 1)

    def post(t, z):
        r2 = (z * z).sum(1, keepdim=True)
        return -z * (1.0 - r2)

    fo = ODESystem(fault_on, 2, [0.0, 0.0], [-3, -3], [3, 3], name="circle", fixed_point=False)
    pf = ODESystem(post, 2, [0.0, 0.0], [-2, -2], [2, 2], name="disc")
    return FaultScenario(fo, pf, name="disc")


def test_two_windows_in_closed_form():
    r = clearing_windows(disc_scenario(), t_max=1.25, resolution=0.05, rtol=1e-9, atol=1e-9)
    assert len(r.windows) == 2
    (a0, b0), (a1, b1) = r.windows
    assert a0 == 0.0
    for got, want in ((b0, 1 / 6), (a1, 5 / 6), (b1, 7 / 6)):
        assert abs(got - want) <= 1.2e-4
    assert r.cct == b0 and r.brackets[0][2] == "exit" and r.brackets[1][2] == "entry"
    assert all(abs(s - u) <= 1e-4 + 1e-12 for s, u, _ in r.brackets)
    # batched bracketing: 26 grid points plus 9 per bracket and pass, 3 edges, 3 passes (50 ms -> 0.05 ms),
    # all on the one fault-on run
    assert r.n_fault_on_runs == 1 and r.n_simulations == 26 + 3 * 9 * 3
    assert "CCT: 166." in r.summary() and "stable window 2" in str(r)


def test_cct_beyond_t_max_is_not_a_number():
    r = clearing_windows(disc_scenario(), t_max=0.1, resolution=0.02)
    assert r.cct is None and r.stable_up_to_t_max
    assert "stable for every clearing time up to t_max = 100.0 ms" in r.summary()
    assert r.windows == [(0.0, 0.1)]


@pytest.mark.parametrize("kw, msg", [
    ({"t_max": 0.0, "resolution": 0.01}, "t_max must be positive"),
    ({"t_max": 1.0, "resolution": -0.01}, "resolution must be positive"),
    ({"t_max": 0.1, "resolution": 0.2}, r"resolution \(0.2 s\) must not exceed t_max \(0.1 s\)"),
    ({"t_max": float("nan"), "resolution": 0.01}, "t_max must be positive and finite"),
    ({"t_max": "1.0", "resolution": 0.01}, r"t_max must be a number \[s\], got '1.0'"),
])
def test_bad_times(kw, msg):
    with pytest.raises(ValueError, match=msg) as exc:
        clearing_windows(disc_scenario(), **kw)
    assert "\n" not in str(exc.value)


def test_case_without_fault():
    with pytest.raises(CaseError, match=r"fault: case 'seed' has no \[fault\] table"):
        clearing_windows(seed_case().with_(fault=None), 1.0, 0.01)


def test_refine_edges_and_windows_helpers():
    calls = []

    def ev(t):
        calls.append(len(t))
        return (t < 0.3337) | (t > 0.71234)

    t = np.linspace(0, 1, 11)
    t2, y2, n, passes = refine_edges(ev, t, ev(t), 1e-4, points_per_pass=15)
    w = windows_from(t2, y2)
    assert abs(w[0][1] - 0.3337) < 1e-4 and abs(w[1][0] - 0.71234) < 1e-4 and passes == len(calls) - 1
    assert calls[1:] == [30, 30, 30]


def test_cct_is_zero_when_clearing_at_once_is_unstable():
    """Started at (2, 0) the circle is outside the disc until 1/3 s and inside until 2/3 s: CCT 0, not 2/3 s."""
    sc = disc_scenario()
    late = FaultScenario(sc.fault_on, sc.post_fault, start=[2.0, 0.0], name="late")
    r = clearing_windows(late, t_max=1.0, resolution=0.05, rtol=1e-9, atol=1e-9)
    assert len(r.windows) == 1 and abs(r.windows[0][0] - 1 / 3) <= 1.2e-4 and abs(r.windows[0][1] - 2 / 3) <= 1.2e-4
    assert r.cct == 0.0
    assert "CCT: 0.0 ms: clearing at once (tc = 0) is already unstable" in r.summary()


@pytest.mark.parametrize("y, want", [
    ([True, True, False, True], 0.2),
    ([False, True, True, False], 0.0),
    ([False, False], 0.0),
    ([True, True, True, True], None),
    ([True, False, False, False], 0.0),
])
def test_critical_clearing_time_rule(y, want):
    from solvers.faults.clearing import critical_clearing_time

    assert critical_clearing_time(np.array([0.0, 0.2, 0.4, 0.6])[: len(y)], np.array(y)) == want


def test_fault_on_samples_interpolate_states_and_their_clearing_map():
    """Between 1 ms samples: Hermite states match a direct run, Hermite post-fault states match the map."""
    from solvers.faults.clearing import fault_on_samples, fault_on_trajectory
    from solvers.faults.scenario import fault_scenario

    sc = fault_scenario(seed_case())
    s = fault_on_samples(sc, 1.0)
    tc = np.random.default_rng(0).uniform(0.0, 1.0, 300)
    direct, _ = fault_on_trajectory(sc, tc)
    assert float((s.at(tc) - direct).abs().max()) < 1e-7
    mapped = sc.to_post_fault(s.at(tc), torch.as_tensor(tc))
    diff = (s.post_at(tc) - mapped).abs().max(0).values
    assert float(diff[0::2].max()) < 1e-9 and float(diff[1::2].max()) < 2e-6
    with pytest.raises(ValueError, match="outside the fault-on samples"):
        s.at([1.5])
    with pytest.raises(ValueError, match=r"needs 1,000,000,001 fault-on samples .* ask for a shorter t_max"):
        fault_on_samples(sc, 1e6)
