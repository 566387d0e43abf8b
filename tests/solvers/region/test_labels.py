"""Labels by forward simulation: kinds, early exits, pole slips, bad input, stages."""

import math

import numpy as np
import pytest
import torch

from solvers import ODESystem, Status, integrate, label, label_details, lyapunov_ellipsoid
from solvers.region.labels import region_event

TIGHT = dict(rtol=1e-9, atol=1e-9)


def test_equilibrium_and_far_point(seed_system):
    z = np.vstack([seed_system.z0, seed_system.z0 + [3.0, 0, 3.0, 0]])
    r = label_details(seed_system, z, 2.25)
    assert r.labels.tolist() == [True, False]
    assert r.time_to_region[0] == 0.0 and math.isinf(r.time_to_region[1])
    assert r.kind == "tlroa" and r.horizon == 2.25 and r.fingerprint == seed_system.fingerprint


def test_pole_slip_is_not_stable(seed_system):
    # the equilibrium shifted by 2 pi in one angle is an equilibrium of the same dynamics, but
    # not the one whose region is asked for
    z = seed_system.z0 + np.array([2 * np.pi, 0, 0, 0])
    r = label_details(seed_system, z, 2.25)
    assert not r.labels[0]
    assert r.status[0] == Status.EVENT
    ell = lyapunov_ellipsoid(seed_system)
    assert not label(seed_system, z, kind="roa", roa_horizon=10.0, ellipsoid=ell)[0]


def test_early_exits_agree_with_plain_runs(seed_system):
    """Labels with the exact early exits equal the end-point test of full-length runs."""
    ell = lyapunov_ellipsoid(seed_system)
    rng = np.random.default_rng(0)
    z = rng.uniform(seed_system.lower, seed_system.upper, size=(300, 4))
    fast = label(seed_system, z, 2.25, ellipsoid=ell)
    full = integrate(seed_system, z, 0.0, 2.25, rtol=1e-5, atol=1e-5, escape=False)
    assert (full.status == Status.FINISHED).all()
    # the initial region is positively invariant: entered by T <=> inside at T
    np.testing.assert_array_equal(fast, ell.contains(full.z).numpy())
    assert 0.05 < fast.mean() < 0.5


def test_tlroa_is_a_subset_of_roa_and_tolerance_stable(seed_system):
    ell = lyapunov_ellipsoid(seed_system)
    rng = np.random.default_rng(1)
    z = rng.uniform(seed_system.lower, seed_system.upper, size=(300, 4))
    t = label(seed_system, z, 0.6, ellipsoid=ell)
    r = label(seed_system, z, kind="roa", ellipsoid=ell)
    assert np.all(r[t]) and r.sum() > t.sum()
    np.testing.assert_array_equal(r, label(seed_system, z, kind="roa", ellipsoid=ell, **TIGHT))


def test_user_system_divergence_is_false():
    # x' = x^2 - x: stable at 0, RoA x < 1, blows up in finite time beyond
    sysm = ODESystem(lambda t, x: x * x - x, 1, [0.0], [-2.0], [2.0])
    r = label_details(sysm, [[0.5], [0.99], [1.2], [1.9]], kind="roa", roa_horizon=20.0)
    assert r.labels.tolist() == [True, True, False, False]
    assert r.status[2] in (Status.ESCAPED, Status.NONFINITE)


def test_bad_input(seed_system):
    with pytest.raises(ValueError, match=r"shape \(batch, 4\)"):
        label(seed_system, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        label(seed_system, [[np.nan, 0, 0, 0]])
    with pytest.raises(ValueError, match="not below wmax"):
        label(seed_system, seed_system.z0 + [0, 40.0, 0, 0])
    with pytest.raises(ValueError, match="kind"):
        label(seed_system, seed_system.z0, kind="lyapunov")
    with pytest.raises(ValueError, match="horizon"):
        label(seed_system, seed_system.z0, horizon=0.0)


def test_staged_system_counts_region_only_in_last_stage(post_fault):
    """At t = 0 the post-fault plant is still ramping: being inside A_ini then does not count."""
    ell = lyapunov_ellipsoid(post_fault)
    ev = region_event(post_fault, ell)
    z0 = torch.as_tensor(post_fault.z0).unsqueeze(0)
    assert not bool(ev.condition(torch.zeros(1), z0, torch.zeros(1, dtype=torch.long))[0])
    assert bool(ev.condition(torch.zeros(1), z0, torch.ones(1, dtype=torch.long))[0])
    r = label_details(post_fault, post_fault.z0, 2.25, ellipsoid=ell)
    # the ramp disturbs the equilibrium, which then returns after the ramp ends at t = 0.5 s
    assert r.labels[0] and r.time_to_region[0] >= 0.5


def test_a_users_horizon_is_never_ignored():
    """label(..., horizon=h, kind="roa") settles within h, not within the 10 s default."""
    import solvers

    f = lambda t, x: -0.5 * x  # noqa: E731  slow decay: reaches A_ini after about 6.7 s
    system = solvers.ODESystem(f, 1, [0.0], [-1.0], [1.0])
    z = np.array([[0.9]])
    r = solvers.label_details(system, z, kind="roa")
    assert r.horizon == solvers.region.labels.ROA_HORIZON
    t_in = float(r.time_to_region[0])
    assert 0 < t_in < 10.0
    assert not solvers.label(system, z, horizon=t_in / 2, kind="roa")[0]       # honoured: too short
    assert solvers.label(system, z, horizon=t_in * 1.5, kind="roa")[0]
    assert solvers.labeller(system, kind="roa", horizon=t_in / 2)(z).tolist() == [False]


def _pendulum(alpha=0.5, torque=0.5, k=1.0):
    import math

    import solvers

    th0 = math.asin(torque / k)
    f = lambda t, z: torch.stack([z[:, 1], -alpha * z[:, 1] + torque - k * torch.sin(z[:, 0])], 1)  # noqa: E731
    return solvers.ODESystem(f, 2, [th0, 0.0], [th0 - math.pi, -6.0], [th0 + math.pi, 6.0],
                             periodic={0: 2 * math.pi}, name="pendulum")


def test_wrapped_labels_of_a_damped_driven_pendulum_agree_with_scipy():
    """Settling at theta* + 2 pi m counts with modulo_period=True, by the scipy reference on every point."""
    import math

    from scipy.integrate import solve_ivp

    import solvers

    s = _pendulum()
    ell = solvers.lyapunov_ellipsoid(s)
    z = np.random.default_rng(5).uniform(s.lower, s.upper, (60, 2))
    strict = solvers.label(s, z, horizon=60.0, kind="roa", ellipsoid=ell, rtol=1e-9, atol=1e-9)
    wrapped = solvers.label(s, z, horizon=60.0, kind="roa", ellipsoid=ell, rtol=1e-9, atol=1e-9, modulo_period=True)

    def rhs(t, y):
        return [y[1], -0.5 * y[1] + 0.5 - math.sin(y[0])]

    want_wrapped, want_strict = [], []
    for z0 in z:
        end = solve_ivp(rhs, (0.0, 60.0), z0, method="DOP853", rtol=1e-10, atol=1e-10).y[:, -1]
        d = end - s.z0
        dw = d.copy()
        dw[0] = (d[0] + math.pi) % (2 * math.pi) - math.pi
        want_wrapped.append(dw @ ell.P @ dw <= ell.level)
        want_strict.append(d @ ell.P @ d <= ell.level)
    np.testing.assert_array_equal(wrapped, want_wrapped)
    np.testing.assert_array_equal(strict, want_strict)
    assert wrapped.sum() > strict.sum()          # some settle a period away
    assert (wrapped | ~strict).all()             # strict-stable points stay stable


def test_wrapped_and_strict_labels_with_a_rotating_orbit_agree_with_scipy():
    """The basin-stability literature's pendulum (damping 0.1, torque 0.5): most runs end on a rotating
    orbit, which the orbit watch (asked for: the rotating orbit attracts) stops early; strict runs that
    settle a period away stop at the copy.  Both kinds of label by the scipy reference (200 s) on every
    point."""
    import math

    from scipy.integrate import solve_ivp

    import solvers

    s = _pendulum(alpha=0.1, torque=0.5)
    ell = solvers.lyapunov_ellipsoid(s)
    z = np.random.default_rng(11).uniform(s.lower, s.upper, (30, 2))
    T = 200.0
    strict = solvers.label_details(s, z, horizon=T, kind="roa", ellipsoid=ell, orbit_exit=True)
    wrapped = solvers.label_details(s, z, horizon=T, kind="roa", ellipsoid=ell, modulo_period=True, orbit_exit=True)

    def rhs(t, y):
        return [y[1], -0.1 * y[1] + 0.5 - math.sin(y[0])]

    want_wrapped, want_strict = [], []
    for z0 in z:
        d = solve_ivp(rhs, (0.0, T), z0, method="DOP853", rtol=1e-10, atol=1e-10).y[:, -1] - s.z0
        dw = d.copy()
        dw[0] = (d[0] + math.pi) % (2 * math.pi) - math.pi
        want_wrapped.append(dw @ ell.P @ dw <= ell.level)
        want_strict.append(d @ ell.P @ d <= ell.level)
    np.testing.assert_array_equal(wrapped.labels, want_wrapped)
    np.testing.assert_array_equal(strict.labels, want_strict)
    assert 0 < strict.labels.sum() < wrapped.labels.sum() < len(z) / 2  # rotating orbits are the rule
    # no run went to the horizon: each stopped settled, at a copy, or on the rotating orbit
    assert (strict.status == int(solvers.Status.EVENT)).all() and (wrapped.status == int(solvers.Status.EVENT)).all()


def test_wrapped_labels_along_runs_lie_in_the_box_and_match_runs_of_their_own():
    """With modulo_period the states passed come back with the angle on the box's copy, labelled as
    runs started there label them (the orbit watch stops the rotating runs on the way)."""
    import solvers

    s = _pendulum(alpha=0.1, torque=0.5)
    z = np.random.default_rng(2).uniform(s.lower, s.upper, (40, 2))
    r = solvers.label_details(s, z, horizon=150.0, kind="roa", modulo_period=True, along=(1.0, 2.5, 4.0), rtol=1e-8,
                              atol=1e-8, orbit_exit=True)
    a = r.along
    assert len(a.z) > 60 and a.labels.any() and not a.labels.all()
    assert ((a.z[:, 0] >= s.lower[0]) & (a.z[:, 0] <= s.upper[0])).all()
    own = solvers.label_details(s, a.z, horizon=150.0, kind="roa", modulo_period=True, rtol=1e-8, atol=1e-8)
    np.testing.assert_array_equal(own.labels, a.labels)


@pytest.mark.slow
def test_labels_of_a_stick_slip_friction_oscillator_agree_with_scipy():
    """The basin-stability literature's friction oscillator (belt speed 1.5, damping ratio 0.05, static /
    dynamic friction 2, dynamic 0.5, v0 = 0.5): steady sliding at disp* = 0.5 + 0.5 e^-3 or a stick-slip
    limit cycle; a non-smooth field (regimes chosen by torch.where).  Settled within 500 s, by the scipy
    reference on every point."""
    import math

    from scipy.integrate import solve_ivp

    import solvers

    vd, xi, musd, mud, v0 = 1.5, 0.05, 2.0, 0.5, 0.5

    def field(disp, vel, where, tanh, exp):
        vrel = vel - vd
        ff = mud + mud * (musd - 1.0) * exp(-abs(vrel) / v0)
        slip, trans = abs(vrel) > 1e-4, abs(disp + 2 * xi * vel) > mud * musd
        acc = where(slip, -disp - 2 * xi * vel - tanh(50 * vrel) * ff,
                    where(trans, -disp - 2 * xi * vel + mud * musd * tanh(50 * ff), -(vel - vd)))
        return where(slip | trans, vel, vd + 0 * vel), acc

    def f(t, z):
        return torch.stack(field(z[:, 0], z[:, 1], torch.where, torch.tanh, torch.exp), 1)

    def rhs(t, q):
        return [float(v) for v in field(np.float64(q[0]), np.float64(q[1]), np.where, np.tanh, np.exp)]

    x0 = mud + mud * (musd - 1.0) * math.exp(-vd / v0)
    s = solvers.ODESystem(f, 2, [x0, 0.0], [0.0, -2.5], [3.0, 0.5], name="friction oscillator")
    ell = solvers.lyapunov_ellipsoid(s)
    z = np.random.default_rng(42).uniform([0.5, -2.0], [2.5, 0.0], (8, 2))
    # the stick-slip cycle attracts: the orbit watch may stop runs on it
    got = solvers.label(s, z, horizon=500.0, kind="roa", ellipsoid=ell, rtol=1e-7, atol=1e-7, orbit_exit=True)
    want = []
    for z0 in z:
        d = solve_ivp(rhs, (0.0, 500.0), z0, method="RK45", rtol=1e-9, atol=1e-9).y[:, -1] - s.z0
        want.append(d @ ell.P @ d <= ell.level)
    np.testing.assert_array_equal(got, want)
    assert 0 < got.sum() < len(got)  # both the steady sliding and the stick-slip cycle


def test_modulo_period_needs_periodic_coordinates():
    import solvers

    plain = solvers.ODESystem(lambda t, x: -x, 1, [0.0], [-1.0], [1.0], name="plain")
    with pytest.raises(ValueError, match="modulo_period=True needs periodic coordinates, and system 'plain'"):
        solvers.label(plain, [[0.5]], kind="roa", modulo_period=True)
    with pytest.raises(ValueError, match="periodic: the period of coordinate 0 must be a positive number"):
        solvers.ODESystem(lambda t, x: -x, 1, [0.0], [-1.0], [1.0], periodic={0: -1.0})
    with pytest.raises(ValueError, match="periodic: coordinate 3 is not an index"):
        solvers.ODESystem(lambda t, x: -x, 1, [0.0], [-1.0], [1.0], periodic={3: 1.0})
    assert solvers.seed_system().periodic == {0: 2 * np.pi, 2: 2 * np.pi}


def test_states_passed_along_the_runs_get_their_closed_form_labels():
    """x' = -x in 2-D, A_ini the disc of radius r: a run from |x0| enters at ln(|x0| / r), and the state
    it passes at t (radius |x0| e^-t) enters t earlier; stable for T exactly when ln(|x0| / r) - t <= T."""
    from solvers import Ellipsoid

    system = ODESystem(lambda t, x: -x, 2, [0.0, 0.0], [-40.0, -40.0], [40.0, 40.0])
    r_in, T = 0.1, 2.0
    ell = Ellipsoid(np.zeros(2), np.eye(2), r_in ** 2, -np.eye(2), 2 * np.eye(2))
    # enters at ln(radius / 0.1); each radius is well away from the thresholds 0.1 e^(T + t) of the
    # times t asked for (an entry is seen at the end of the step that made it)
    radius = np.array([0.5, 0.65, 1.0, 1.6, 3.0, 30.0])
    z = np.stack([radius / math.sqrt(2), radius / math.sqrt(2)], axis=1)
    times = (0.1, 0.5, 1.0)
    res = label_details(system, z, T, ellipsoid=ell, along=times, rtol=1e-10, atol=1e-10)
    entry = np.log(radius / r_in)
    np.testing.assert_array_equal(res.labels, entry <= T)
    a = res.along
    assert a.z.shape[1] == 2 and set(a.t) <= set(times)
    # a run stops on entering A_ini: it passes only the times before its entry
    np.testing.assert_array_equal(np.bincount(a.origin, minlength=len(z)),
                                  [sum(t < e for t in times) for e in entry])
    np.testing.assert_allclose(np.linalg.norm(a.z, axis=1), radius[a.origin] * np.exp(-a.t), rtol=1e-7)
    np.testing.assert_array_equal(a.labels, entry[a.origin] - a.t <= T)
    # an entry is seen at the end of the step that made it: at most one step late
    lag = a.time_to_region[a.labels] - (entry[a.origin] - a.t)[a.labels]
    assert np.all((lag > -1e-9) & (lag < 0.05)), lag
    assert np.all(np.isinf(a.time_to_region[~a.labels]))
    # a run that is not stable for T passes states that are: ln 16 - 1 < 2 < ln 16 - 0.5
    assert not res.labels[3]
    assert a.labels[(a.origin == 3) & (a.t == 1.0)].tolist() == [True]
    assert a.labels[(a.origin == 3) & (a.t == 0.5)].tolist() == [False]


def test_along_labels_agree_with_fresh_labels_of_the_states_passed(seed_system):
    rng = np.random.default_rng(3)
    z = rng.uniform(seed_system.lower, seed_system.upper, (1500, 4))
    plain = label_details(seed_system, z)
    res = label_details(seed_system, z, along=(0.05, 0.1, 0.15), batch_size=400)
    # the runs go on to T + 0.15 s, the labels of the points themselves are the same
    np.testing.assert_array_equal(res.labels, plain.labels)
    np.testing.assert_allclose(res.time_to_region, plain.time_to_region, rtol=1e-9)  # steps fit the longer span
    a = res.along
    assert len(a.labels) > 2 * len(z) and 0.05 < a.labels.mean() < 0.95
    inside = seed_system.in_domain(torch.as_tensor(a.z)).numpy()
    np.testing.assert_array_equal(label(seed_system, a.z[inside]), a.labels[inside])


@pytest.mark.parametrize("along, match", [
    ((0.1, -0.2), "along times"), ((float("nan"),), "along times"),
    (0.1, "sequence of times"), (("0.1",), "along times"),
])
def test_bad_along_times_are_one_line_errors(seed_system, along, match):
    with pytest.raises(ValueError, match=match) as exc:
        label_details(seed_system, seed_system.z0, along=along)
    assert "\n" not in str(exc.value)


def test_along_needs_a_system_of_one_stage(post_fault):
    with pytest.raises(ValueError, match="along needs a system with one stage"):
        label_details(post_fault, post_fault.z0, along=(0.1,))
    assert label_details(post_fault, post_fault.z0, along=()).along is None   # no times: none asked for
