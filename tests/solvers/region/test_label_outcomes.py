"""Labels that are right or say they are not decided, against closed forms and scipy's DOP853 at rtol 1e-10, atol 1e-12.

The tolerance audit (runs that reach the horizon are run again tighter), the numerical ends that
decide no label (the step limit above all), and the orbit watch, off by default since it stops runs
that shadow a saddle orbit.
"""

import math
import warnings
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import solvers
from solvers import ODESystem, Status, label_details, lyapunov_ellipsoid
from solvers.region.labels import ToleranceWarning, UndecidedLabelWarning


def _truth(rhs, z, ell, T):
    """Whether scipy's run from each point enters ``ell`` within ``T`` [s], and when."""
    P, c, level = ell.P, ell.center, ell.level

    def inside(t, x):
        d = x - c
        return d @ P @ d - level

    inside.terminal = True
    inside.direction = -1
    y, te = [], []
    for z0 in z:
        d0 = z0 - c
        if d0 @ P @ d0 <= level:
            y.append(True), te.append(0.0)
            continue
        sol = solve_ivp(rhs, (0.0, T), z0, method="DOP853", rtol=1e-10, atol=1e-12, events=inside)
        hit = len(sol.t_events[0]) > 0
        y.append(hit), te.append(sol.t_events[0][0] if hit else np.inf)
    return np.array(y), np.array(te)


def _oscillator_truth(zeta, z, ell, T, dt=0.01):
    """Whether x'' + 2 zeta x' + x = 0 from each point (x, x') enters ``ell`` within ``T`` [s], and when:
    its closed-form solution on a grid of ``dt`` [s], the first entry refined by brentq."""
    from scipy.optimize import brentq

    wd = math.sqrt(1.0 - zeta ** 2)

    def state(t, x0, v0):
        a, b = x0, (v0 + zeta * x0) / wd
        c, s_ = np.cos(wd * t), np.sin(wd * t)
        e = np.exp(-zeta * t)
        x = e * (a * c + b * s_)
        return np.stack([x, e * (wd * (b * c - a * s_)) - zeta * x], -1)

    def excess(t, x0, v0):
        d = state(t, x0, v0) - ell.center
        return np.einsum("...i,ij,...j->...", d, ell.P, d) - ell.level

    t = np.arange(0.0, T + dt, dt)
    y, te = [], []
    for x0, v0 in z:
        g = excess(t, x0, v0)
        k = np.flatnonzero(g <= 0)
        if not len(k):
            y.append(False), te.append(np.inf)
        elif k[0] == 0:
            y.append(True), te.append(0.0)
        else:
            y.append(True), te.append(brentq(excess, t[k[0] - 1], t[k[0]], args=(x0, v0), xtol=1e-12))
    return np.array(y), np.array(te)


def _oscillator(zeta):
    return ODESystem(lambda t, x: torch.stack([x[..., 1], -x[..., 0] - 2 * zeta * x[..., 1]], -1), 2, [0.0, 0.0],
                     [-1.0, -1.0], [1.0, 1.0], name=f"oscillator zeta={zeta:g}")


def test_a_lightly_damped_oscillator_is_labelled_as_scipy_labels_it():
    """x'' + 2 zeta x' + x = 0, zeta = 1e-2, 530 s, labelled at rtol = atol = 1e-4: there the
    integrator's error cancels the damping, and runs that enter the initial region after 450 s never do
    (three of these six). The audit finds the tolerance deciding, labels them again tighter and says so.
    (The same cancellation at the default 1e-5 needs zeta = 2e-3 and 3,150 s, ten times the steps; the
    defaults' audit is checked on the random weakly damped systems below.)"""
    zeta, T, tol = 1e-2, 530.0, 1e-4
    s = _oscillator(zeta)
    ell = lyapunov_ellipsoid(s)
    z = np.random.default_rng(5).uniform(-1, 1, (6, 2))
    want, te = _oscillator_truth(zeta, z, ell, T)
    assert want.any() and not want.all() and (te[want] > 450).all()  # late entries: the tolerance's cases
    unaudited = label_details(s, z, T, "roa", ellipsoid=ell, rtol=tol, atol=tol, audit=0)
    assert (unaudited.labels != want).sum() >= 3  # without the audit, these labels are wrong
    with pytest.warns(ToleranceWarning, match="the integrator's tolerance decides labels here"):
        r = label_details(s, z, T, "roa", ellipsoid=ell, rtol=tol, atol=tol)
    assert r.audit["changed"] > 0 and r.audit["rtol"] < tol  # the audit's case
    np.testing.assert_array_equal(r.labels[r.decided], want[r.decided])
    assert r.decided.mean() >= 0.9


def test_a_run_stopped_by_the_step_limit_is_undecided_not_unstable():
    """The step limit is a numerical end: no label, a warning, and the learner's store keeps the status."""
    s = _oscillator(0.05)
    ell = lyapunov_ellipsoid(s)
    z = np.array([[0.9, 0.0], [0.0, 0.5]])
    with pytest.warns(UndecidedLabelWarning, match=r"2 of 2 labels are not decided.*2 MAX_STEPS"):
        r = label_details(s, z, 400.0, "roa", ellipsoid=ell, rtol=1e-10, atol=1e-12, max_steps=300)
    assert (r.status == int(Status.MAX_STEPS)).all() and not r.decided.any()
    full = label_details(s, z, 400.0, "roa", ellipsoid=ell, rtol=1e-10, atol=1e-12, max_steps=10**6)
    want, _ = _truth(lambda t, x: [x[1], -x[0] - 0.1 * x[1]], z, ell, 400.0)
    assert full.decided.all() and full.labels.tolist() == want.tolist() == [True, True]


def test_the_learner_trains_on_decided_labels_only(tmp_path):
    """Rows whose runs hit the step limit stay out of the training data, are counted per round and
    keep their status in the store, where a refit leaves them out too."""
    import sampling
    from sampling.refit import label_rows
    from sampling.store import LabelStore
    from surrogate import StabilitySurrogate

    # x' = -x + x^3, y' = -y: stable for |x| < 1; runs that diverge slowly hit a limit of 20 steps
    s = ODESystem(lambda t, x: torch.stack([-x[..., 0] + x[..., 0] ** 3, -x[..., 1]], -1), 2, [0.0, 0.0],
                  [-2.0, -1.0], [2.0, 1.0], name="cubic")
    template = StabilitySurrogate(s, hidden=(8,), n_members=2, epochs=3, batch_size=64)
    with LabelStore(tmp_path / "labels.zarr", "run", fingerprint=s.fingerprint, dim=2) as store:
        learner = sampling.ActiveLearner(s, template, kind="roa", roa_horizon=30.0, n_val=40, n_val_band=20,
                                         pool_size=500, store=store, label_options={"max_steps": 20})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UndecidedLabelWarning)
            _, history = learner.run(label_budget=120, batch_size=40, max_rounds=1)
        data = store.read()
    rounds = history.rounds
    stored = data.select("uniform", "acquired")
    undecided = stored.status == int(Status.MAX_STEPS)
    assert undecided.any() and (~undecided).any()
    trained = learner.data_["z"]
    # no training point is one whose run hit the step limit
    assert not (np.abs(trained[:, None, :] - stored.z[undecided][None]).sum(-1) == 0).any()
    assert not label_rows(data, "roa", 30.0)[data.status == int(Status.MAX_STEPS)].any()
    assert sum(r["undecided"] for r in rounds) >= int(undecided.sum())


def _saddle(a):
    """Rotation at 2 pi rad/s with r'/r = -a (r^2 - 1)(r^2 - 4) and z' = -z: the cycle r = 1 attracts in z
    and repels in r, a saddle orbit and the basin's boundary; r = 2 is an attracting cycle."""

    def f(t, x):
        r2 = x[..., 0] ** 2 + x[..., 1] ** 2
        g = -a * (r2 - 1) * (r2 - 4)
        return torch.stack([g * x[..., 0] - 2 * math.pi * x[..., 1], g * x[..., 1] + 2 * math.pi * x[..., 0],
                            -x[..., 2]], -1)

    def polar(t, y):  # (r, z): the rotation drops out
        return [-a * (y[0] ** 2 - 1) * (y[0] ** 2 - 4) * y[0], -y[1]]

    return ODESystem(f, 3, [0, 0, 0], [-2.5, -2.5, -1], [2.5, 2.5, 1], name=f"saddle orbit a={a:g}"), polar


def _polar_truth(polar, z, ell, T):
    """:func:`_truth` of the saddle system in (r, z): its initial region is round in (x, y) about 0, so
    entering it depends on r and z alone, and scipy need not follow the hundreds of turns."""
    P = ell.P
    assert np.allclose(P[:2, :2], P[0, 0] * np.eye(2)) and not P[:2, 2].any() and not ell.center.any()
    flat = SimpleNamespace(P=np.diag([P[0, 0], P[2, 2]]), center=np.zeros(2), level=ell.level)
    return _truth(polar, np.c_[np.hypot(z[:, 0], z[:, 1]), z[:, 2]], flat, T)


@pytest.mark.parametrize("a, T, n", [(0.01, 400.0, 12), pytest.param(0.002, 1500.0, 8, marks=pytest.mark.slow)])
def test_runs_that_leave_a_saddle_orbit_slowly_are_labelled_as_scipy_labels_them(a, T, n):
    """Points just inside the saddle cycle spiral out of it for hundreds of turns, then settle.  The
    default labels (no orbit watch) are scipy's; the watch, asked for, stops most of them as on an
    orbit: why it is off by default."""
    s, polar = _saddle(a)
    rng = np.random.default_rng(3)
    r = rng.uniform(0.99, 0.999, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    z = np.c_[r * np.cos(phi), r * np.sin(phi), rng.uniform(-1, 1, n)]
    ell = lyapunov_ellipsoid(s)
    want, te = _polar_truth(polar, z, ell, T)
    assert want.all() and (te > 0.4 * T).all()
    got = label_details(s, z, T, "roa", ellipsoid=ell)
    assert got.decided.all()
    np.testing.assert_array_equal(got.labels, want)
    watched = label_details(s, z, T, "roa", ellipsoid=ell, orbit_exit=True)
    assert (watched.labels != want).any()


def test_an_orbit_watch_needs_an_end_time():
    from solvers.ode.orbits import OrbitWatch

    s = _oscillator(0.1)
    with pytest.raises(TypeError, match="t_end"):
        OrbitWatch(s, 4, window=1.0)
    with pytest.raises(ValueError, match=r"t_end \[s\] must be finite"):
        OrbitWatch(s, 4, window=1.0, t_end=float("inf"))


@pytest.mark.parametrize("bad", [-1, 1.5, True, "4"])
def test_a_bad_audit_or_step_limit_is_refused_by_name(bad):
    s = _oscillator(0.1)
    with pytest.raises(ValueError, match="audit must be a number of runs >= 0"):
        label_details(s, np.zeros((1, 2)) + 0.5, 5.0, "roa", audit=bad)
    with pytest.raises(ValueError, match="max_steps must be a positive integer"):
        label_details(s, np.zeros((1, 2)) + 0.5, 5.0, "roa", max_steps=bad if bad != 1.5 else 0)


@st.composite
def _systems(draw):
    """A random linear system x' = A x (a lightly damped mode, in 3-D also a real one, in random
    coordinates), perhaps with a weak quadratic term, and a horizon."""
    dim = draw(st.sampled_from([2, 3]))
    zeta = 10 ** draw(st.floats(-3, -1))
    omega = draw(st.floats(0.5, 2.0))
    J = np.zeros((dim, dim))
    J[:2, :2] = [[-zeta * omega, omega], [-omega, -zeta * omega]]
    if dim == 3:
        J[2, 2] = -draw(st.floats(0.05, 2.0))
    seed = draw(st.integers(0, 2**16))
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(dim, dim)))
    A = Q @ J @ Q.T
    eps = draw(st.sampled_from([0.0, 0.02]))
    b = rng.normal(size=dim)
    T = draw(st.floats(20.0, 400.0))  # the horizon [s]
    return A, eps, b, T, seed


@settings(max_examples=16, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(_systems())
def test_labels_of_random_weakly_damped_systems_are_scipys_or_undecided(case):
    """A label may be undecided, never wrong: linear and weakly nonlinear 2-D and 3-D systems with
    damping ratios down to 1e-3, from points that enter the initial region around the horizon (there the
    defaults' labels without the audit are wrong on up to 6 of 8 points of an example)."""
    A, eps, b, T, seed = case
    dim = len(A)
    At = torch.as_tensor(A)
    bt = torch.as_tensor(b)

    def f(t, x):
        return x @ At.T + eps * (x[..., :1] ** 2) * bt

    def rhs(t, x):
        return A @ x + eps * x[0] ** 2 * b

    s = ODESystem(f, dim, np.zeros(dim), -np.ones(dim), np.ones(dim), name="random")
    ell = lyapunov_ellipsoid(s)
    # points that enter the initial region around the horizon, where the tolerance may decide: on its
    # surface, pushed out by the slowest mode's growth over a time from 0.3 T to 1.5 T
    rng = np.random.default_rng(seed + 1)
    decay = -np.linalg.eigvals(A).real.max()
    s_dirs = rng.normal(size=(8, dim))
    surface = ell.from_sphere(s_dirs / np.linalg.norm(s_dirs, axis=1, keepdims=True))
    z = np.clip(surface * np.exp(decay * T * rng.uniform(0.3, 1.5, (8, 1))), -1, 1)
    want, te = _truth(rhs, z, ell, T)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ToleranceWarning)
        got = label_details(s, z, T, "roa", ellipsoid=ell)
    ok = got.decided
    # an entry within 1e-6 of the horizon is the horizon's own call, at any tolerance
    sharp = np.abs(te - T) > 1e-6 * T
    np.testing.assert_array_equal(got.labels[ok & sharp], want[ok & sharp])


def test_every_run_names_why_it_stopped():
    """Outcomes by cause: settled, not settled by the horizon, escaped, step limit; on the plant, pole slips
    and unreachable angles; with the orbit watch, a periodic orbit; strict periodic labels, a copy."""
    from solvers.ode.status import Outcome

    # x' = -x + x^3, y' = -y: |x| < 1 settles, |x| > 1 escapes
    s = ODESystem(lambda t, x: torch.stack([-x[..., 0] + x[..., 0] ** 3, -x[..., 1]], -1), 2, [0.0, 0.0],
                  [-2.0, -1.0], [2.0, 1.0], name="cubic")
    z = np.array([[0.5, 0.5], [1.5, 0.0], [0.999, 0.2], [-0.3, 0.1]])
    r = label_details(s, z, 3.0, "roa")
    want = [Outcome.SETTLED, Outcome.ESCAPED, Outcome.NOT_SETTLED, Outcome.SETTLED]
    assert r.outcome.tolist() == [int(o) for o in want]
    assert r.outcome_counts() == {"settled": 2, "escaped": 1, "not settled": 1}
    assert ((r.outcome == int(Outcome.SETTLED)) == r.labels).all()
    with pytest.warns(UndecidedLabelWarning):
        lim = label_details(s, z, 30.0, "roa", max_steps=8)
    assert set(lim.outcome[~lim.decided].tolist()) == {int(Outcome.STEP_LIMIT)}

    plant = solvers.seed_system()
    zp = np.random.default_rng(1).uniform(plant.lower, plant.upper, (300, 4))
    rp = label_details(plant, zp, kind="roa")
    names = rp.outcome_counts()
    assert set(names) == {"settled", "pole slip", "unreachable"} and sum(names.values()) == 300
    assert ((rp.outcome == int(Outcome.SETTLED)) == rp.labels).all()

    th0 = math.asin(0.5)  # the driven pendulum, damping 0.1, torque 0.5: it rotates or settles a turn away
    pend = ODESystem(lambda t, x: torch.stack([x[..., 1], -0.1 * x[..., 1] + 0.5 - torch.sin(x[..., 0])], -1), 2,
                     [th0, 0.0], [th0 - math.pi, -10.0], [th0 + math.pi, 10.0], periodic={0: 2 * math.pi})
    zz = np.random.default_rng(11).uniform(pend.lower, pend.upper, (30, 2))
    rw = label_details(pend, zz, 200.0, "roa", orbit_exit=True)
    assert {"periodic orbit", "settled elsewhere"} <= set(rw.outcome_counts())
