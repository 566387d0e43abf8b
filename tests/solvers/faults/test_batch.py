"""Clearing windows of many plant faults in one batched run equal those of one call per fault."""

from dataclasses import replace

import numpy as np
import pytest

from solvers.faults.batch import clearing_windows_many, family_groups
from solvers.faults.clearing import clearing_windows
from solvers.faults.scenario import fault_scenario, seed_fault_case
from tests.solvers.faults.test_clearing import disc_scenario


#: Edges to 1 ms and post-fault runs of 4 s: a comparison of two ways to one scan needs no more.
QUICK = {"tol": 1e-3, "horizon": 4.0}


def _gains(case, kp, ki):
    return case.with_(converters=tuple(replace(c, kp=kp, ki=ki) for c in case.converters))


@pytest.mark.slow
def test_many_equals_one_call_each():
    """Two PLL gain pairs and one slower id ramp (its own family: other switching instants); edges to 1 ms
    and a horizon of 4 s (the seed plant settles well before it), which the comparison allows."""
    c = seed_fault_case()
    slow = c.with_(fault=replace(c.fault, ramp_rate=0.5 * np.asarray(c.fault.ramp_rate)))
    cases = [_gains(c, 0.02, 1.0), slow, c]
    scs = [fault_scenario(cc) for cc in cases]
    assert family_groups(scs) == [[0, 2], [1]]
    many = clearing_windows_many(scs, 1.2, 0.1, **QUICK)
    for sc, got in zip(scs, many):
        want = clearing_windows(sc, 1.2, 0.1, **QUICK)
        assert got.cct == want.cct
        assert got.windows == want.windows
        assert got.n_simulations == want.n_simulations
        np.testing.assert_array_equal(got.stable, want.stable)
        np.testing.assert_array_equal(got.evaluated_t, want.evaluated_t)
    assert len({r.cct for r in many}) == 3


def test_refuses_other_systems():
    with pytest.raises(TypeError, match="scenario 0: clearing_windows_many takes plant fault scenarios"):
        clearing_windows_many([disc_scenario()], 1.0, 0.1)


@pytest.mark.slow
def test_a_killed_run_resumes_from_its_passes(tmp_path, monkeypatch):
    """The run dies in its second pass; started again over the same directory it reads the first pass back,
    simulates the rest, and gives what an uninterrupted run gives."""
    import solvers.faults.batch as batch

    c = seed_fault_case()
    scs = [fault_scenario(c), fault_scenario(_gains(c, 0.03, 2.0))]
    want = clearing_windows_many(scs, 1.2, 0.1, **QUICK)
    real = batch._outcomes
    calls = []

    def dies_in_pass_two(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt("killed")
        return real(*args, **kwargs)

    monkeypatch.setattr(batch, "_outcomes", dies_in_pass_two)
    with pytest.raises(KeyboardInterrupt):
        clearing_windows_many(scs, 1.2, 0.1, checkpoint=tmp_path / "passes", **QUICK)
    assert sorted(p.name for p in (tmp_path / "passes").iterdir()) == ["family0000-pass000.npz"]
    calls.clear()
    monkeypatch.setattr(batch, "_outcomes", lambda *a, **k: (calls.append(1), real(*a, **k))[1])
    got = clearing_windows_many(scs, 1.2, 0.1, checkpoint=tmp_path / "passes", **QUICK)
    assert len(calls) == 2  # the refinement passes (0.1 s to 1 ms: two); the grid was read back
    for a, b in zip(got, want):
        assert a.cct == b.cct and a.windows == b.windows and a.n_simulations == b.n_simulations
        np.testing.assert_array_equal(a.evaluated_t, b.evaluated_t)
        np.testing.assert_array_equal(a.time_to_region, b.time_to_region)
    calls.clear()
    again = clearing_windows_many(scs, 1.2, 0.1, checkpoint=tmp_path / "passes", **QUICK)
    assert not calls and [r.cct for r in again] == [r.cct for r in want]
    with pytest.raises(ValueError, match="holds the passes of another scan"):
        clearing_windows_many(scs, 1.2, 0.05, checkpoint=tmp_path / "passes", **QUICK)
