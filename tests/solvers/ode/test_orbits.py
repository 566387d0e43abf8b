"""The orbit watch (solvers.ode.orbits): runs drawn to a periodic orbit stop early, settling runs never do."""

import math

import numpy as np
import pytest
import torch

import solvers
from solvers.ode.events import Event
from solvers.ode.orbits import OrbitWatch, autonomous
from solvers.ode.status import Status


def _ring(c=0.25):
    """dr/dt = c r (r^2 - 1)(4 - r^2), dphi/dt = 1: a stable focus at 0 whose basin is r < 1, and an
    attracting cycle at r = 2 that takes every r > 1 (closed form)."""

    def f(t, z):
        x, y = z[:, 0], z[:, 1]
        r2 = x * x + y * y
        g = c * (r2 - 1) * (4 - r2)
        return torch.stack([-y + x * g, x + y * g], 1)

    return solvers.ODESystem(f, 2, [0.0, 0.0], [-3.0, -3.0], [3.0, 3.0], name="ring")


def _ring_points(n=60, seed=3):
    rng = np.random.default_rng(seed)
    r = np.concatenate([rng.uniform(0.05, 0.8, n // 2), rng.uniform(1.2, 2.9, n - n // 2)])
    phi = rng.uniform(0, 2 * np.pi, n)
    return np.stack([r * np.cos(phi), r * np.sin(phi)], 1), r


@pytest.mark.parametrize("tol", [1e-5, 1e-8])
def test_runs_onto_a_limit_cycle_stop_early_with_the_closed_form_labels(tol):
    s = _ring()
    z, r = _ring_points()
    T = 200.0
    watch = OrbitWatch(s, len(z), window=T / 64, t_end=T)
    ell = solvers.lyapunov_ellipsoid(s)
    events = [solvers.region.labels.region_event(s, ell), watch.event()]
    sol = solvers.integrate(s, z, 0.0, T, rtol=tol, atol=tol, events=events)
    on_cycle = r > 1
    assert (sol.status == int(Status.EVENT)).all()
    np.testing.assert_array_equal(sol.event.numpy(), np.where(on_cycle, 1, 0))
    assert float(sol.t[torch.as_tensor(on_cycle)].max()) < 0.3 * T      # found within a few tens of seconds
    got = solvers.label(s, z, horizon=T, kind="roa", rtol=tol, atol=tol, orbit_exit=True)
    np.testing.assert_array_equal(got, r < 1)
    # without the watch, every run on the cycle goes to the horizon (the tolerance audit of those runs is
    # checked on its own, tests/solvers/region/test_label_outcomes.py)
    full = solvers.label_details(s, z, horizon=T, kind="roa", rtol=tol, atol=tol, orbit_exit=False, audit=0)
    np.testing.assert_array_equal(full.labels, r < 1)
    assert (full.status[on_cycle] == int(Status.FINISHED)).all()        # without it: run to the horizon


def test_a_slowly_damped_spiral_is_no_orbit():
    """x'' + 2 zeta x' + x = 0 with zeta = 0.01: the returns to any section contract by 6 % a turn,
    towards the equilibrium; every run settles (within 600 s) and none is stopped as on an orbit."""
    zeta = 0.01
    s = solvers.ODESystem(lambda t, z: torch.stack([z[:, 1], -z[:, 0] - 2 * zeta * z[:, 1]], 1), 2, [0.0, 0.0],
                          [-1.0, -1.0], [1.0, 1.0], name="light damping")
    z = np.random.default_rng(0).uniform(-1, 1, (40, 2))
    res = solvers.label_details(s, z, horizon=600.0, kind="roa", orbit_exit=True)
    assert res.labels.all()
    assert np.isfinite(res.time_to_region).all()


def test_pendulum_points_that_spiral_in_near_the_equilibrium_settle():
    """Points near theta* of the driven pendulum (damping 0.1, torque 0.5) whose returns contract onto
    the equilibrium itself: once taken for an orbit by the contraction estimate alone."""
    alpha, torque = 0.1, 0.5
    th0 = math.asin(torque)
    s = solvers.ODESystem(lambda t, z: torch.stack([z[:, 1], -alpha * z[:, 1] + torque - torch.sin(z[:, 0])], 1),
                          2, [th0, 0.0], [th0 - math.pi, -10.0], [th0 + math.pi, 10.0], periodic={0: 2 * math.pi})
    z = np.array([[0.41972426, 0.36320779], [0.42052643, -0.33538054], [0.49308681, -0.39958863],
                  [-0.89421502, -0.23304338], [0.6953225, 0.37743445]])
    for rtol, atol in ((1e-5, 1e-5), (1e-8, 1e-6)):
        for wrapped in (False, True):
            got = solvers.label(s, z, horizon=300.0, kind="roa", rtol=rtol, atol=atol, modulo_period=wrapped)
            assert got.all(), (rtol, wrapped, got)


def test_time_dependent_dynamics_are_not_watched():
    def f(t, z):  # a damped oscillator whose time runs at a rate that varies
        return torch.stack([z[:, 1], -z[:, 0] - 0.2 * z[:, 1]], 1) * (1 + 0.1 * torch.cos(t)).unsqueeze(1)

    s = solvers.ODESystem(f, 2, [0.0, 0.0], [-1.0, -1.0], [1.0, 1.0], name="forced")
    assert not autonomous(s) and autonomous(_ring())
    z = [[0.5, 0.1]]
    assert solvers.label(s, z, horizon=60.0, kind="roa").tolist() == [True]  # default: not watched, no error
    with pytest.raises(ValueError, match="orbit_exit=True needs dynamics that do not depend on time, and f of "
                                         "system 'forced' does"):
        solvers.label(s, z, kind="roa", orbit_exit=True)
    with pytest.raises(ValueError, match="orbit_exit must be True, False or None"):
        solvers.label(_ring(), z, kind="roa", orbit_exit="yes")


def test_plants_are_not_watched():
    assert solvers.seed_system().watch_orbits is False
    assert _ring().watch_orbits is False  # off by default: a saddle orbit passes for an attracting one


def test_indexed_events_see_each_samples_own_index_through_compaction():
    """An indexed condition gets the rows' batch indices, also after stopped rows leave the working set."""
    s = solvers.ODESystem(lambda t, z: torch.zeros_like(z), 1, [0.0], [-1.0], [1.0], name="still")
    n = 64
    seen = []

    def due(t, z, stage, idx):
        seen.append(idx.clone())
        return t >= 0.05 * idx.to(t.dtype)

    sol = solvers.integrate(s, np.zeros((n, 1)), 0.0, 10.0, method="rk4", dt=0.01,
                            events=[Event("due", due, indexed=True)])
    due_at = 0.05 * np.arange(n)
    assert ((sol.t.numpy() >= due_at - 1e-9) & (sol.t.numpy() <= due_at + 0.01 + 1e-9)).all()
    assert any(len(i) < n for i in seen)                             # compacted on the way
    with pytest.raises(ValueError, match="an indexed condition has no rows form"):
        Event("bad", due, rows=(lambda *a: None, ()), indexed=True)


def test_a_spiral_slower_than_the_crossings_noise_that_settles_in_time_is_no_orbit():
    """zeta = 5e-5: the returns move about 1e-5 box widths a turn, below the floor of agreement; a run
    just outside an initial region of radius 0.3 still enters it (at about 86 s, horizon 200 s)."""
    import dataclasses

    zeta = 5e-5
    s = solvers.ODESystem(lambda t, z: torch.stack([z[:, 1], -z[:, 0] - 2 * zeta * z[:, 1]], 1), 2, [0.0, 0.0],
                          [-1.0, -1.0], [1.0, 1.0], name="very light damping")
    ell = solvers.lyapunov_ellipsoid(s)
    ell = dataclasses.replace(ell, level=float(ell.P[0, 0]) * 0.3**2)
    z = [[0.3015, 0.0], [0.0, -0.3015]]
    full = solvers.label_details(s, z, horizon=200.0, kind="roa", ellipsoid=ell, orbit_exit=False)
    assert full.labels.all() and (full.time_to_region > 20).all()
    watched = solvers.label_details(s, z, horizon=200.0, kind="roa", ellipsoid=ell, orbit_exit=True)
    np.testing.assert_array_equal(watched.labels, full.labels)


def test_each_run_is_watched_on_its_own_orbit_through_compaction():
    """Rows with orbits of their own (the cycle's radius a is a conserved third coordinate) and rows that
    stop early (so the working set is compacted): each cycle row stops on its own cycle."""
    c = 0.3

    def f(t, z):
        x, y, a = z[:, 0], z[:, 1], z[:, 2]
        r2 = x * x + y * y
        g = c * (r2 - 0.25) * (a * a - r2)
        return torch.stack([-y + x * g, x + y * g, torch.zeros_like(a)], 1)

    s = solvers.ODESystem(f, 3, [0.0, 0.0, 2.0], [-3.0, -3.0, 1.0], [3.0, 3.0, 3.0], name="rings",
                          fixed_point=False)
    rng = np.random.default_rng(4)
    n = 48
    a = rng.uniform(1.0, 2.5, n)
    r = np.where(np.arange(n) % 3 == 0, 0.3, rng.uniform(0.6, 2.9, n))  # a third start at 0.3: they go to 0
    phi = rng.uniform(0, 2 * np.pi, n)
    z = np.stack([r * np.cos(phi), r * np.sin(phi), a], 1)
    inward = r < 0.5
    near_zero = Event("near 0", lambda t, zz, st: zz[:, 0] ** 2 + zz[:, 1] ** 2 < 0.05**2)
    T = 300.0
    sol = solvers.integrate(s, z, 0.0, T, rtol=1e-7, atol=1e-7,
                            events=[near_zero, OrbitWatch(s, n, window=T / 64, t_end=T).event()])
    np.testing.assert_array_equal(sol.event.numpy(), np.where(inward, 0, 1))
    end = sol.z.numpy()
    np.testing.assert_allclose(np.hypot(end[~inward, 0], end[~inward, 1]), a[~inward], atol=2e-3)
    assert float(sol.t[torch.as_tensor(~inward)].max()) < T / 2
