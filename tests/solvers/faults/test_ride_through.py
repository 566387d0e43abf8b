"""Ride-through profiles: the answer, the margin, and a profile without recovery as a cleared fault."""

import numpy as np
import pytest

from anchors import SEED_CCT
from solvers.faults.clearing import clearing_outcomes
from dataclasses import replace

from solvers.faults.ride_through import RideThroughProfile, ride_through, ride_through_many
from solvers.faults.scenario import fault_scenario
from solvers.ode.status import Status
from solvers.plant.case import CaseError, seed_case


#: Post-fault runs of 4 s (the seed plant settles well before): where two ways to one scan are compared.
QUICK = {"tol": 1e-2, "horizon": 4.0}


@pytest.fixture(scope="module")
def seed():
    return seed_case()


def test_no_recovery_is_the_bolted_fault_cleared_then(seed):
    """v0 = 0 held for tc, then back at once: the seed fault cleared at tc (CCT 738.2 ms)."""
    tcs = [0.70, 0.78]
    want = clearing_outcomes(fault_scenario(seed), tcs).stable
    got = [ride_through(seed, RideThroughProfile(0.0, tc), max_scale=1.0, n_scales=1).rides_through for tc in tcs]
    assert list(want) == [True, False] and got == list(want)


def test_margin_of_a_bolted_dip_is_the_cct(seed):
    r = ride_through(seed, RideThroughProfile(0.0, 0.5), n_scales=4)
    assert r.rides_through and r.status == int(Status.EVENT)  # entered the initial region
    assert r.margin * 0.5 == pytest.approx(SEED_CCT, abs=0.5 * 1e-4 + 1e-4)
    assert "rides through; margin 1.476" in r.summary()


def test_recovery_and_shallower_dips_ride_further(seed):
    """A linear recovery after the dip is more fault time than the dip alone (a smaller margin of the dip's
    length), and a shallower dip rides through longer."""
    alone = ride_through(seed, RideThroughProfile(0.0, 0.3), n_scales=4, **QUICK)
    ramp = ride_through(seed, RideThroughProfile(0.0, 0.3, recovery=0.3, steps=10), n_scales=4, **QUICK)
    shallow = ride_through(seed, RideThroughProfile(0.004, 0.3), n_scales=4, **QUICK)
    assert ramp.margin * 0.6 > alone.margin * 0.3 > ramp.margin * 0.3
    assert shallow.margin is None or shallow.margin > alone.margin
    assert np.all(np.diff(ramp.scales) > 0) and ramp.n_simulations == len(ramp.scales)


def test_bad_profiles(seed):
    for kw, msg in ((dict(retained_voltage=1.0, duration=0.1), "retained_voltage must be a number in [0, 1)"),
                    (dict(retained_voltage=0.1, duration=0.0), "duration must be positive"),
                    (dict(retained_voltage=0.1, duration=0.1, recovery=-1), "recovery must be a number >= 0"),
                    (dict(retained_voltage=0.1, duration=0.1, recovery=0.1, steps=0), "steps must be a positive")):
        with pytest.raises(ValueError, match=msg.replace("[", r"\[").replace("(", r"\(").replace(")", r"\)")):
            RideThroughProfile(**kw)
    with pytest.raises(TypeError, match="profile must be a RideThroughProfile"):
        ride_through(seed, (0.0, 0.5))
    with pytest.raises(CaseError, match="has no \\[fault\\] table"):
        ride_through(seed.with_(fault=None), RideThroughProfile(0.0, 0.5))


@pytest.mark.slow
def test_many_cases_equal_one_call_each(seed):
    other = seed.with_(converters=tuple(replace(c, kp=0.04, ki=2.0) for c in seed.converters))
    prof = RideThroughProfile(0.0, 0.3, recovery=0.2, steps=4)
    many = ride_through_many([seed, other], prof, n_scales=3, **QUICK)
    for case, got in zip((seed, other), many):
        want = ride_through(case, prof, n_scales=3, **QUICK)
        assert got.margin == want.margin and got.rides_through == want.rides_through
        np.testing.assert_array_equal(got.scales, want.scales)
    assert many[0].margin != many[1].margin


def test_a_killed_scan_resumes_from_its_passes(seed, tmp_path, monkeypatch):
    """As the clearing-time scan: every finished pass is on disk, a run started again reads them back and
    simulates only the rest, with the answer of an uninterrupted run; progress counts the post-fault runs."""
    import solvers.faults.ride_through as rt

    prof = RideThroughProfile(0.0, 0.3)
    counted = []
    want = ride_through(seed, prof, n_scales=4, **QUICK, progress=counted.append)
    assert sum(counted) == want.n_simulations
    real, calls = rt._outcomes, []

    def dies_in_pass_two(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt("killed")
        return real(*args, **kwargs)

    monkeypatch.setattr(rt, "_outcomes", dies_in_pass_two)
    with pytest.raises(KeyboardInterrupt):
        ride_through(seed, prof, n_scales=4, **QUICK, checkpoint=tmp_path / "passes")
    assert sorted(p.name for p in (tmp_path / "passes").iterdir()) == ["family0000-pass000.npz"]
    calls.clear()
    monkeypatch.setattr(rt, "_outcomes", lambda *a, **k: (calls.append(1), real(*a, **k))[1])
    got = ride_through(seed, prof, n_scales=4, **QUICK, checkpoint=tmp_path / "passes")
    assert len(calls) == len([p for p in (tmp_path / "passes").iterdir()]) - 1  # all but the grid simulated
    assert got.margin == want.margin and got.n_simulations == want.n_simulations
    np.testing.assert_array_equal(got.scales, want.scales)
    with pytest.raises(ValueError, match="holds the passes of another scan"):
        ride_through(seed, RideThroughProfile(0.0, 0.31), n_scales=4, **QUICK, checkpoint=tmp_path / "passes")
