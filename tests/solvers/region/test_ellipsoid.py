"""The Lyapunov initial region: P solves the Lyapunov equation, surface sampling, dV/dt check."""

import numpy as np
import pytest
import torch

from solvers import ODESystem, lyapunov_ellipsoid
from solvers.region.ellipsoid import sphere_points


def _linear(A):
    At = torch.as_tensor(A, dtype=torch.float64)
    return ODESystem(lambda t, x: x @ At.T, len(A), np.zeros(len(A)), -np.ones(len(A)), np.ones(len(A)))


def test_P_solves_lyapunov_equation(seed_system):
    ell = lyapunov_ellipsoid(seed_system)
    A, P = ell.A, ell.P
    np.testing.assert_allclose(P @ A + A.T @ P + np.eye(4), 0, atol=1e-9 * np.abs(P).max())
    assert np.all(np.linalg.eigvalsh(P) > 0)
    np.testing.assert_allclose(A, seed_system.jacobian(), rtol=1e-10, atol=1e-10)
    assert ell.level == 1e-3


def test_linear_system_closed_form_and_custom_Q():
    A = np.array([[-1.0, 2.0], [-2.0, -1.0]])
    Q = np.diag([2.0, 1.0])
    ell = lyapunov_ellipsoid(_linear(A), level=0.5, Q=Q)
    np.testing.assert_allclose(ell.P @ A + A.T @ ell.P + Q, 0, atol=1e-12)


def test_surface_points_lie_on_the_level_set_and_spread(seed_system):
    ell = lyapunov_ellipsoid(seed_system)
    z = ell.sample_surface(512, seed=3)
    np.testing.assert_allclose(ell.value(z).numpy(), ell.level, rtol=1e-10)
    s = ell.to_sphere(z)
    np.testing.assert_allclose(ell.from_sphere(s), z, atol=1e-12)
    # quasi-uniform: the mean direction is near zero and no two points coincide
    assert np.linalg.norm(s.mean(0)) < 0.05
    d = np.linalg.norm(s[:, None] - s[None], axis=2) + np.eye(len(s)) * 9
    assert d.min() > 1e-3
    assert not np.allclose(ell.sample_surface(64, seed=1), ell.sample_surface(64, seed=2))


def test_contains_numpy_and_torch(seed_system):
    ell = lyapunov_ellipsoid(seed_system)
    z = np.vstack([seed_system.z0, seed_system.z0 + 10])
    assert ell.contains(z).tolist() == [True, False]
    assert ell.contains(torch.as_tensor(z)).tolist() == [True, False]


def test_dV_dt_negative_on_surface_of_seed_case(seed_system):
    ell = lyapunov_ellipsoid(seed_system)
    z = torch.as_tensor(ell.sample_surface(2000, seed=5))
    f = seed_system.vector_field(z)
    vdot = 2 * (((z - torch.as_tensor(ell.center)) @ torch.as_tensor(ell.P)) * f).sum(1)
    assert float(vdot.max()) < 0


def test_level_is_shrunk_with_a_warning_where_dV_dt_fails():
    # x' = -x + x^3: the linear Lyapunov function fails outside |x| < 1
    sysm = ODESystem(lambda t, x: -x + x**3, 1, [0.0], [-2.0], [2.0])
    with pytest.warns(UserWarning, match="shrank the initial region"):
        ell = lyapunov_ellipsoid(sysm, level=4.0)
    # P = 1/2, so V = x^2 / 2 and the surface |x| = sqrt(2 level) must be below 1
    assert np.sqrt(2 * ell.level) < 1.0
    assert ell.level < 4.0


def test_bad_input():
    sysm = _linear(np.array([[-1.0, 0.0], [0.0, -2.0]]))
    with pytest.raises(ValueError, match="level must be positive"):
        lyapunov_ellipsoid(sysm, level=-1)
    with pytest.raises(ValueError, match="Q must be 2 x 2"):
        lyapunov_ellipsoid(sysm, Q=np.eye(3))
    with pytest.raises(ValueError, match="symmetric positive definite"):
        lyapunov_ellipsoid(sysm, Q=-np.eye(2))
    unstable = _linear(np.array([[1.0, 0.0], [0.0, -1.0]]))
    with pytest.raises(ValueError, match="not Hurwitz"):
        lyapunov_ellipsoid(unstable)


def test_sphere_points_unit_norm():
    for d in (1, 2, 3, 5):
        s = sphere_points(33, d, seed=0)
        assert s.shape == (33, d)
        np.testing.assert_allclose(np.linalg.norm(s, axis=1), 1.0)
