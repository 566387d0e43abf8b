"""Reverse-time TLRoA of the time-varying post-fault seed plant, checked by forward labels from t = 0.

The post-fault plant ramps id back for 0.5 s; its TLRoA is the region at the clearing instant
t = 0, built by runs from the A_ini surface at t = T down to t = 0 (inputs integrated
backwards).  A run started on the surface at t = s lands on a point that enters A_ini at time s
in the final stage: inside TLRoA(T) for s < T, outside for s > T (as
tests/solvers/region/test_reverse_time.py checks for the steady plant by shifting the boundary points
along the flow, which a time-varying system does not allow).
"""

import numpy as np
import pytest

from solvers import Status, fault_scenario, integrate, label, label_details, reverse_time_tlroa, seed_case

TIGHT = dict(rtol=1e-9, atol=1e-9)
T = 2.25


@pytest.fixture(scope="module")
def staged():
    sc = fault_scenario(seed_case())
    res = reverse_time_tlroa(sc.post_fault, T, 24, ellipsoid=sc.ellipsoid, n_samples=3, seed=2)
    return sc.post_fault, sc.ellipsoid, res


def test_staged_runs_finish_and_samples_come_after_the_ramp(staged):
    post, _, res = staged
    assert post.n_stages > 1 and post.switch_times[-1] == pytest.approx(0.5)
    assert (res.status == Status.FINISHED).mean() > 0.8 and len(res.boundary) > 0
    assert len(res.interior) > 0 and np.all(res.interior_time >= post.switch_times[-1])


def test_backward_run_points_are_stable_forward_from_t0(staged):
    post, ell, res = staged
    r = label_details(post, res.interior, T, kind="tlroa", ellipsoid=ell, **TIGHT)
    assert r.labels.all()
    np.testing.assert_allclose(r.time_to_region, res.interior_time, atol=0.02)
    # the post-fault (roa) label of the same points: they settle after clearing
    assert label(post, res.interior, kind="roa", ellipsoid=ell, **TIGHT).all()


def test_just_inside_and_just_beyond_the_end_points(staged):
    post, ell, res = staged
    z_ini = res.initial[res.boundary_index]
    n = len(z_ini)
    starts = np.concatenate([np.full(n, T - 0.05), np.full(n, T + 0.05)])
    sol = integrate(post, np.vstack([z_ini, z_ini]), starts, 0.0, **TIGHT)
    ok = (sol.status.numpy() == Status.FINISHED) & post.is_state(sol.z).numpy()
    inside, beyond = sol.z[:n][ok[:n]], sol.z[n:][ok[n:]]
    assert len(inside) >= 0.8 * n and len(beyond) >= 0.8 * n
    assert label(post, inside, T, kind="tlroa", ellipsoid=ell, **TIGHT).all()
    assert not label(post, beyond, T, kind="tlroa", ellipsoid=ell, **TIGHT).any()
