"""Reverse-time TLRoA checked by forward simulation, on the seed case and a closed-form system."""

import numpy as np
import pytest

from solvers import ODESystem, Status, integrate, label, label_details, lyapunov_ellipsoid, reverse_time_tlroa

TIGHT = dict(rtol=1e-9, atol=1e-9)


@pytest.fixture(scope="module")
def seed_tlroa(seed_system):
    ell = lyapunov_ellipsoid(seed_system)
    return ell, reverse_time_tlroa(seed_system, 2.25, 60, ellipsoid=ell, n_samples=6, seed=1)


def test_result_shapes_and_status(seed_tlroa, seed_system):
    ell, res = seed_tlroa
    assert res.initial.shape == (60, 4)
    np.testing.assert_allclose(ell.value(res.initial).numpy(), ell.level, rtol=1e-9)
    assert res.boundary.shape == (int((res.status == Status.FINISHED).sum()), 4)
    assert len(res.interior) == len(res.interior_time) == len(res.interior_index)
    assert np.all((res.interior_time > 0) & (res.interior_time < 2.25))
    assert res.fingerprint == seed_system.fingerprint and res.horizon == 2.25
    s = res.summary()
    assert s["runs"] == 60 and s["boundary_points"] == len(res.boundary)


def test_interior_points_are_labelled_stable(seed_tlroa, seed_system):
    ell, res = seed_tlroa
    r = label_details(seed_system, res.interior, 2.25, ellipsoid=ell, **TIGHT)
    assert r.labels.all()
    # each sample's forward time-to-region equals its reverse time s
    np.testing.assert_allclose(r.time_to_region, res.interior_time, atol=0.02)


def test_just_inside_true_and_just_outside_false(seed_tlroa, seed_system):
    ell, res = seed_tlroa
    b = res.boundary
    inside = integrate(seed_system, b, 0.0, 0.05, **TIGHT).z       # time-to-region T - 0.05
    outside = integrate(seed_system, b, 0.0, -0.05, **TIGHT).z     # time-to-region T + 0.05
    assert seed_system.is_state(outside).all()
    assert label(seed_system, inside, 2.25, ellipsoid=ell, **TIGHT).all()
    assert not label(seed_system, outside, 2.25, ellipsoid=ell, **TIGHT).any()


def test_explicit_initial_points_and_validation(seed_system):
    ell = lyapunov_ellipsoid(seed_system)
    z = ell.sample_surface(4, seed=0)
    res = reverse_time_tlroa(seed_system, 0.5, initial=z, ellipsoid=ell, n_samples=0)
    np.testing.assert_array_equal(res.initial, z)
    assert len(res.interior) == 0 and len(res.boundary) == 4
    with pytest.raises(ValueError, match="horizon"):
        reverse_time_tlroa(seed_system, -1.0, 4, ellipsoid=ell)
    with pytest.raises(ValueError, match="n_initial"):
        reverse_time_tlroa(seed_system, 1.0, 0, ellipsoid=ell)
    with pytest.raises(ValueError, match="initial"):
        reverse_time_tlroa(seed_system, 1.0, initial=np.zeros((2, 3)), ellipsoid=ell)


def test_closed_form_linear_system():
    # x' = -x in 2-D: V = |x|^2 / 2 (P = I/2), the level set |x| = r0; after reverse time s the
    # run is at |x| = r0 e^s exactly
    sysm = ODESystem(lambda t, x: -x, 2, [0, 0], [-5, -5], [5, 5])
    ell = lyapunov_ellipsoid(sysm, level=0.02)
    r0 = np.sqrt(2 * 0.02)
    res = reverse_time_tlroa(sysm, 1.0, 16, ellipsoid=ell, n_samples=4)
    np.testing.assert_allclose(np.linalg.norm(res.boundary, axis=1), r0 * np.e, rtol=1e-8)
    np.testing.assert_allclose(np.linalg.norm(res.interior, axis=1), r0 * np.exp(res.interior_time), rtol=1e-7)
