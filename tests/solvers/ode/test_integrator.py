"""The batched integrator against scipy and closed forms: accuracy, order, reverse time, per-sample
status, events, dense output, stages, and input validation."""

import math

import numpy as np
import pytest
import torch
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from solvers import Event, ODESystem, Status, integrate

F64 = torch.float64


# ----------------------------------------------------------------------------- textbook systems
def _vdp(t, x):
    return torch.stack([x[:, 1], (1 - x[:, 0] ** 2) * x[:, 1] - x[:, 0]], 1)


def _vdp_np(t, x):
    return [x[1], (1 - x[0] ** 2) * x[1] - x[0]]


DAMP = 0.3


def _pend(t, x):
    return torch.stack([x[:, 1], -torch.sin(x[:, 0]) - DAMP * x[:, 1]], 1)


def _pend_np(t, x):
    return [x[1], -math.sin(x[0]) - DAMP * x[1]]


def _pend0(t, x):
    return torch.stack([x[:, 1], -torch.sin(x[:, 0])], 1)


def _pend0_np(t, x):
    return [x[1], -math.sin(x[0])]


A_LIN = np.array([[-0.5, 2.0, 0.0], [-2.0, -0.5, 0.3], [0.0, 0.4, -1.0]])
_A_LIN_T = torch.tensor(A_LIN, dtype=F64)


def _lin(t, x):
    return x @ _A_LIN_T.T


def _lin_np(t, x):
    return A_LIN @ x


LV = (1.5, 1.0, 3.0, 1.0)  # x' = a x - b x y, y' = d x y - c y


def _lv(t, x):
    a, b, c, d = LV
    return torch.stack([a * x[:, 0] - b * x[:, 0] * x[:, 1], d * x[:, 0] * x[:, 1] - c * x[:, 1]], 1)


def _lv_np(t, x):
    a, b, c, d = LV
    return [a * x[0] - b * x[0] * x[1], d * x[0] * x[1] - c * x[1]]


SYSTEMS = {
    "vdp": (ODESystem(_vdp, 2, [0, 0], [-3, -3], [3, 3], name="vdp"), _vdp_np,
            np.array([[2.0, 0.0], [0.5, -1.0], [-1.0, 2.0]]), 5.0),
    "pendulum": (ODESystem(_pend, 2, [0, 0], [-4, -4], [4, 4], name="pend"), _pend_np,
                 np.array([[1.0, 0.0], [2.5, 1.0], [-0.3, -2.0]]), 5.0),
    "linear": (ODESystem(_lin, 3, [0, 0, 0], [-2] * 3, [2] * 3, name="lin"), _lin_np,
               np.array([[1.0, 0.0, 0.5], [-0.5, 1.0, 1.0]]), 3.0),
    "lotka_volterra": (ODESystem(_lv, 2, [3.0, 1.5], [0, 0], [10, 10], name="lv"), _lv_np,
                       np.array([[1.0, 1.0], [4.0, 2.0]]), 5.0),
}


def _scipy(f_np, z0, t0, t1, t_eval=None):
    out = []
    for z in np.atleast_2d(z0):
        sol = solve_ivp(f_np, (t0, t1), z, method="DOP853", rtol=1e-12, atol=1e-12, t_eval=t_eval)
        assert sol.status == 0
        out.append(sol.y.T if t_eval is not None else sol.y[:, -1])
    return np.array(out)


def _assert_rel(got, ref, rel):
    got = np.asarray(got)
    ref = np.asarray(ref)
    scale = np.maximum(np.abs(ref), np.linalg.norm(ref, axis=-1, keepdims=True))
    err = np.max(np.abs(got - ref) / scale)
    assert err < rel, f"relative error {err:.3g} exceeds {rel:g}"


@pytest.mark.parametrize("method", ["dopri5", "tsit5"])
@pytest.mark.parametrize("name", list(SYSTEMS))
def test_adaptive_matches_scipy(name, method):
    system, f_np, z0, T = SYSTEMS[name]
    sol = integrate(system, z0, 0.0, T, method=method, rtol=1e-10, atol=1e-12)
    assert (sol.status == Status.FINISHED).all()
    assert torch.equal(sol.t, torch.full((len(z0),), T, dtype=F64))
    assert (sol.n_steps > 10).all() and (sol.n_rejected >= 0).all()
    # f(t0) and the initial step's probe, then 6 new stages per attempted step (FSAL)
    assert torch.equal(sol.n_rhs, 2 + 6 * (sol.n_steps + sol.n_rejected))
    assert sol.status.dtype == torch.int8
    _assert_rel(sol.z.numpy(), _scipy(f_np, z0, 0.0, T), 1e-6)
    assert sol.method == method and sol.rtol == 1e-10 and sol.atol == 1e-12


@pytest.mark.parametrize("name", list(SYSTEMS))
def test_rk4_matches_scipy(name):
    system, f_np, z0, T = SYSTEMS[name]
    sol = integrate(system, z0, 0.0, T, method="rk4", dt=4e-3)
    assert (sol.status == Status.FINISHED).all()
    # T / dt steps (plus at most one roundoff sliver, see test_rk4_no_roundoff_sliver_step)
    n = round(T / 4e-3)
    assert ((sol.n_steps == n) | (sol.n_steps == n + 1)).all()
    assert (sol.n_rhs == 5 * sol.n_steps + 1).all()  # 4 stages + f at the new point, plus f(t0)
    _assert_rel(sol.z.numpy(), _scipy(f_np, z0, 0.0, T), 1e-6)


def test_rk4_step_count_and_last_step_shortened():
    system = ODESystem(lambda t, x: -x, 1, [0], [-2], [2])
    times = []
    spy = Event("spy", lambda t, z, st: times.append(float(t[0])) or torch.zeros(1, dtype=torch.bool))
    sol = integrate(system, [[1.0]], 0.0, 1.0, method="rk4", dt=0.3, events=[spy])
    assert times == pytest.approx([0.0, 0.3, 0.6, 0.9, 1.0], abs=1e-15) and times[-1] == 1.0
    assert int(sol.n_steps[0]) == 4 and float(sol.t[0]) == 1.0
    # RK4 of x' = -x multiplies by 1 - h + h^2/2 - h^3/6 + h^4/24 per step
    g = lambda h: 1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24  # noqa: E731
    assert float(sol.z[0, 0]) == pytest.approx(g(0.3) ** 3 * g(0.1), rel=1e-14)


def test_rk4_no_roundoff_sliver_step():
    system = ODESystem(lambda t, x: -x, 1, [0], [-2], [2])
    sol = integrate(system, [[1.0]], 0.0, 1.0, method="rk4", dt=0.1)
    assert int(sol.n_steps[0]) == 10


def test_linear_matches_expm_forward_and_reverse():
    system, _, z0, _ = SYSTEMS["linear"]
    fwd = integrate(system, z0, 0.0, 2.0, rtol=1e-11, atol=1e-13)
    _assert_rel(fwd.z.numpy(), z0 @ expm(A_LIN * 2.0).T, 1e-8)
    # reverse time: from t0 = 2 back to t1 = 0.5 is the flow for -1.5 s
    rev = integrate(system, z0, 2.0, 0.5, rtol=1e-11, atol=1e-13)
    assert (rev.status == Status.FINISHED).all()
    assert torch.equal(rev.t, torch.full((len(z0),), 0.5, dtype=F64))
    _assert_rel(rev.z.numpy(), z0 @ expm(-A_LIN * 1.5).T, 1e-8)
    rev4 = integrate(system, z0, 2.0, 0.5, method="rk4", dt=2e-3)
    _assert_rel(rev4.z.numpy(), z0 @ expm(-A_LIN * 1.5).T, 1e-8)


def test_time_dependent_rhs_and_per_sample_times():
    """x' = -x + sin t: closed form; each sample has its own [t0, t1], in both directions."""
    system = ODESystem(lambda t, x: -x + torch.sin(t).unsqueeze(1), 1, [0], [-3], [3])

    def exact(x0, t0, t1):
        p = lambda t: (np.sin(t) - np.cos(t)) / 2  # noqa: E731
        return (x0 - p(t0)) * np.exp(-(t1 - t0)) + p(t1)

    x0 = np.array([1.0, 0.5, 2.0])
    t0 = np.array([0.0, 0.5, 1.0])
    t1 = np.array([2.0, 2.5, 1.5])
    for method, kw in (("dopri5", dict(rtol=1e-11, atol=1e-13)), ("rk4", dict(dt=1e-3))):
        sol = integrate(system, x0[:, None], t0, t1, method=method, **kw)
        np.testing.assert_array_equal(sol.t.numpy(), t1)
        np.testing.assert_allclose(sol.z[:, 0].numpy(), exact(x0, t0, t1), rtol=1e-8)
        back = integrate(system, x0[:, None], t1, t0, method=method, **kw)
        np.testing.assert_array_equal(back.t.numpy(), t0)
        np.testing.assert_allclose(back.z[:, 0].numpy(), exact(x0, t1, t0), rtol=1e-8)


def test_zero_length_span_finishes_at_once():
    system, _, z0, _ = SYSTEMS["vdp"]
    sol = integrate(system, z0, [0.0, 1.0, 2.0], [0.0, 1.0, 2.0], rtol=1e-8, atol=1e-10)
    assert (sol.status == Status.FINISHED).all() and (sol.n_steps == 0).all()
    assert torch.equal(sol.z, torch.as_tensor(z0))


# ----------------------------------------------------------------------------- order
def test_rk4_global_order_is_four():
    system = ODESystem(_pend0, 2, [0, 0], [-4, -4], [4, 4])
    z0 = np.array([[1.0, 0.5]])
    ref = _scipy(_pend0_np, z0, 0.0, 2.0)[0]
    dts = np.array([0.1, 0.05, 0.025, 0.0125])
    errs = [np.linalg.norm(integrate(system, z0, 0.0, 2.0, method="rk4", dt=dt).z[0].numpy() - ref) for dt in dts]
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert 3.7 <= slope <= 4.3, slope


@pytest.mark.parametrize("method", ["dopri5", "tsit5"])
def test_adaptive_global_order_with_forced_steps(method):
    """Loose tolerances and a small h_max force (nearly) fixed steps: global error ~ h^5."""
    system = ODESystem(lambda t, x: torch.stack([x[:, 1], -x[:, 0]], 1), 2, [0, 0], [-2, -2], [2, 2])
    exact = np.array([math.cos(4.0), -math.sin(4.0)])
    hs = np.array([0.2, 0.1, 0.05, 0.025])
    errs = []
    for h in hs:
        sol = integrate(system, [[1.0, 0.0]], 0.0, 4.0, method=method, rtol=0.5, atol=0.5, h_max=h)
        assert int(sol.n_rejected[0]) == 0
        assert round(4.0 / h) <= int(sol.n_steps[0]) <= round(4.0 / h) + 3
        errs.append(np.linalg.norm(sol.z[0].numpy() - exact))
    slope = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert 4.6 <= slope <= 5.5, slope


@pytest.mark.parametrize("method", ["dopri5", "tsit5"])
def test_error_decreases_with_rtol(method):
    system, f_np, _, _ = SYSTEMS["vdp"]
    z0 = np.array([[2.0, 0.0]])
    ref = _scipy(f_np, z0, 0.0, 4.0)[0]
    rtols = [1e-4, 1e-6, 1e-8, 1e-10]
    errs, steps = [], []
    for r in rtols:
        sol = integrate(system, z0, 0.0, 4.0, method=method, rtol=r, atol=r * 1e-2)
        errs.append(np.linalg.norm(sol.z[0].numpy() - ref))
        steps.append(int(sol.n_steps[0]))
    assert all(b < a for a, b in zip(errs, errs[1:])), errs
    assert all(b > a for a, b in zip(steps, steps[1:])), steps
    assert errs[-1] < 1e-8 and errs[0] > 1e-9
    # roughly proportional to the tolerance: at least a factor 10 over two decades
    assert all(b < a / 10 for a, b in zip(errs, errs[1:])), errs


def test_h_max_caps_steps():
    system, _, z0, _ = SYSTEMS["linear"]
    free = integrate(system, z0, 0.0, 3.0, rtol=1e-6, atol=1e-8)
    capped = integrate(system, z0, 0.0, 3.0, rtol=1e-6, atol=1e-8, h_max=0.01)
    assert (free.n_steps < 150).all()
    assert (capped.n_steps >= 300).all()


# ----------------------------------------------------------------------------- reverse time
@pytest.mark.parametrize("method", ["dopri5", "tsit5"])
def test_forward_then_backward_returns_to_start(method):
    system = ODESystem(_pend0, 2, [0, 0], [-4, -4], [4, 4])
    z0 = torch.tensor([[1.0, 0.0], [2.0, 0.5], [-0.5, 1.0]], dtype=F64)
    fwd = integrate(system, z0, 0.0, 5.0, method=method, rtol=1e-11, atol=1e-13)
    _assert_rel(fwd.z.numpy(), _scipy(_pend0_np, z0.numpy(), 0.0, 5.0), 1e-7)
    back = integrate(system, fwd.z, 5.0, 0.0, method=method, rtol=1e-11, atol=1e-13)
    assert (back.status == Status.FINISHED).all()
    assert torch.equal(back.t, torch.zeros(3, dtype=F64))
    torch.testing.assert_close(back.z, z0, rtol=0, atol=1e-8)
    # energy is conserved along the way
    energy = lambda z: 0.5 * z[:, 1] ** 2 - torch.cos(z[:, 0])  # noqa: E731
    torch.testing.assert_close(energy(fwd.z), energy(z0), rtol=0, atol=1e-9)


# ----------------------------------------------------------------------------- per-sample status
def _mixed_f(t, x):
    """(x, y1, y2, p): x' = x^2 (blows up at t = 1/x0), (y1, y2) rotates at rate p, p' = 0."""
    p = x[:, 3]
    return torch.stack([x[:, 0] ** 2, p * x[:, 2], -p * x[:, 1], torch.zeros_like(p)], 1)


MIXED = ODESystem(_mixed_f, 4, [0, 0, 0, 0], [-2, -2, -2, 0], [2, 2, 2, 1000], name="mixed")
# event: only for p == 2, when y1 turns negative (t = pi/4)
MIXED_EVENT = Event("y1<0 for p=2", lambda t, z, st: (z[:, 3] == 2.0) & (z[:, 1] < 0))


@pytest.mark.parametrize("method", ["dopri5", "tsit5"])
def test_mixed_batch_statuses_and_independence(method):
    z0 = torch.tensor(
        [
            [-1.0, 1.0, 0.0, 1.0],   # finishes: x = -1/3, y = (cos 2, -sin 2)
            [1.0, 1.0, 0.0, 1.0],    # x blows up at t = 1: leaves the escape box |x| <= 6
            [-1.0, 1.0, 0.0, 500.0],  # fast rotation: needs far more than max_steps
            [-1.0, 1.0, 0.0, 2.0],   # event at t = pi/4
            [-0.5, 0.0, 1.0, 3.0],   # finishes: x = -1/4
        ],
        dtype=F64,
    )
    kw = dict(method=method, rtol=1e-10, atol=1e-12, max_steps=300, events=[MIXED_EVENT])
    sol = integrate(MIXED, z0, 0.0, 2.0, **kw)
    expect = [Status.FINISHED, Status.ESCAPED, Status.MAX_STEPS, Status.EVENT, Status.FINISHED]
    assert [Status(int(s)) for s in sol.status] == expect
    assert sol.count() == {"FINISHED": 2, "ESCAPED": 1, "MAX_STEPS": 1, "EVENT": 1}
    assert sol.event.tolist() == [-1, -1, -1, 0, -1]
    # finished samples
    assert sol.t[0] == 2.0 and sol.t[4] == 2.0
    np.testing.assert_allclose(sol.z[0].numpy(), [-1 / 3, math.cos(2), -math.sin(2), 1.0], rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(sol.z[4].numpy(), [-0.25, math.sin(6), math.cos(6), 3.0], rtol=1e-8, atol=1e-9)
    # escaped: x = 1/(1 - t) passes 6 at t = 5/6, long before the pole
    assert 5 / 6 <= float(sol.t[1]) < 0.95 and float(sol.z[1, 0]) > 6.0
    # step limit: stopped early, after exactly max_steps attempts
    assert float(sol.t[2]) < 2.0
    assert int(sol.n_steps[2] + sol.n_rejected[2]) == 300
    # event: just after pi/4
    assert math.pi / 4 <= float(sol.t[3]) < math.pi / 4 + 0.1 and float(sol.z[3, 1]) < 0
    # samples are independent: the good ones alone give the same numbers
    for i in (0, 3, 4):
        alone = integrate(MIXED, z0[i:i + 1], 0.0, 2.0, **kw)
        assert int(alone.status[0]) == int(sol.status[i])
        torch.testing.assert_close(alone.z[0], sol.z[i], rtol=1e-12, atol=1e-12)
        torch.testing.assert_close(alone.t[0], sol.t[i], rtol=1e-12, atol=1e-12)
        assert int(alone.n_steps[0]) == int(sol.n_steps[i])


@pytest.mark.parametrize("method", ["dopri5", "rk4"])
def test_rows_that_stop_early_stay_frozen_until_compacted(method):
    # 60 rows that run to the end around the 5 of the mixed batch, so that the stopped rows are
    # fewer than 1/COMPACT_SHARE of the working set and wait in it, frozen, for a while
    from solvers.ode.integrator import COMPACT_SHARE

    special = torch.tensor([[1.0, 1.0, 0.0, 1.0], [-1.0, 1.0, 0.0, 500.0], [-1.0, 1.0, 0.0, 2.0]], dtype=F64)
    filler = torch.tensor([[-1.0, 1.0, 0.0, 1.0]], dtype=F64).expand(60, 4)
    z0 = torch.cat([filler[:30], special, filler[30:]])
    assert 3 * COMPACT_SHARE < len(z0)
    t1 = torch.full((len(z0),), 2.0, dtype=F64)
    t1[5] = 0.5  # one filler row finishes early: it must not be revived by later steps
    kw = dict(method=method, max_steps=300, events=[MIXED_EVENT])
    kw.update(dict(rtol=1e-10, atol=1e-12) if method == "dopri5" else dict(dt=1e-2))
    sol = integrate(MIXED, z0, 0.0, t1, **kw)
    for i in (5, 30, 31, 32, 40):
        alone = integrate(MIXED, z0[i:i + 1], 0.0, t1[i:i + 1], **kw)
        for name in ("t", "z", "status", "event", "n_steps", "n_rejected", "n_rhs"):
            # integer counts exactly; times and states to round-off (batched products differ in the last bits)
            torch.testing.assert_close(getattr(alone, name)[0], getattr(sol, name)[i], rtol=1e-9, atol=1e-9)
    assert int(sol.status[5]) == Status.FINISHED and float(sol.t[5]) == 0.5
    assert Status(int(sol.status[30])) == Status.ESCAPED and Status(int(sol.status[32])) == Status.EVENT


def test_blow_up_is_a_status_not_an_exception():
    system = ODESystem(lambda t, x: x ** 2, 1, [0], [-2], [2])
    for method, kw in (("dopri5", dict(rtol=1e-8, atol=1e-10)), ("tsit5", dict(rtol=1e-8, atol=1e-10)),
                       ("rk4", dict(dt=0.01))):
        esc = integrate(system, [[1.0], [-1.0]], 0.0, 2.0, method=method, **kw)
        assert [Status(int(s)) for s in esc.status] == [Status.ESCAPED, Status.FINISHED]
        assert float(esc.z[1, 0]) == pytest.approx(-1 / 3, rel=1e-6)
        free = integrate(system, [[1.0], [-1.0]], 0.0, 2.0, method=method, escape=False, **kw)
        assert Status(int(free.status[0])) in (Status.NONFINITE, Status.STEP_TOO_SMALL)
        assert Status(int(free.status[1])) == Status.FINISHED
        assert float(free.t[0]) < 1.05
        assert float(free.z[1, 0]) == float(esc.z[1, 0])


def test_nonfinite_derivative_is_a_status():
    # x' = -1/sqrt(x) reaches x = 0 in finite time, then the field is NaN
    system = ODESystem(lambda t, x: -1.0 / torch.sqrt(x), 1, [1.0], [-1.0], [2.0])
    sol = integrate(system, [[1.0], [2.0]], 0.0, 1.0, rtol=1e-8, atol=1e-10, escape=False)
    assert Status(int(sol.status[0])) in (Status.NONFINITE, Status.STEP_TOO_SMALL)
    assert 0.6 < float(sol.t[0]) < 2 / 3 + 1e-6
    assert Status(int(sol.status[1])) == Status.FINISHED
    # x^(3/2) = x0^(3/2) - 1.5 t
    assert float(sol.z[1, 0]) == pytest.approx((2 ** 1.5 - 1.5) ** (2 / 3), rel=1e-7)
    start = integrate(system, [[-1.0]], 0.0, 1.0, rtol=1e-8, atol=1e-10)
    assert Status(int(start.status[0])) == Status.NONFINITE and int(start.n_steps[0]) == 0


# ----------------------------------------------------------------------------- events
def _damped_osc(t, x):
    return torch.stack([x[:, 1], -x[:, 0] - 0.5 * x[:, 1]], 1)


@pytest.mark.parametrize("method,kw", [("dopri5", dict(rtol=1e-8, atol=1e-10)), ("rk4", dict(dt=0.05))])
def test_terminal_event_stops_at_first_accepted_step_inside(method, kw):
    system = ODESystem(_damped_osc, 2, [0, 0], [-3, -3], [3, 3])
    r = 0.2
    log = []

    def inside(t, z, st):
        norm = z.norm(dim=1)
        log.append((float(t[0]), float(norm[0])))
        return norm < r

    sol = integrate(system, [[2.0, 0.0]], 0.0, 50.0, method=method, events=[Event("ball", inside)], **kw)
    assert Status(int(sol.status[0])) == Status.EVENT and int(sol.event[0]) == 0
    times, norms = np.array(log).T
    # called at t0 and at every accepted step, in order (a rejected step re-checks the same point)
    assert times[0] == 0.0 and np.all(np.diff(times) >= 0)
    assert len(np.unique(times)) == int(sol.n_steps[0]) + 1
    assert float(sol.t[0]) == times[-1] and norms[-1] < r and np.all(norms[:-1] >= r)
    assert float(sol.z[0].norm()) == pytest.approx(norms[-1], rel=1e-15)
    assert 1.0 < float(sol.t[0]) < 50.0
    if method == "rk4":
        np.testing.assert_allclose(times, 0.05 * np.arange(len(times)), rtol=0, atol=1e-12)


def test_event_true_at_start_stops_at_t0():
    system = ODESystem(_damped_osc, 2, [0, 0], [-3, -3], [3, 3])
    never = Event("never", lambda t, z, st: torch.zeros(z.shape[0], dtype=torch.bool))
    ball = Event("ball", lambda t, z, st: z.norm(dim=1) < 0.5)
    z0 = torch.tensor([[0.1, 0.1], [2.0, 0.0]], dtype=F64)
    sol = integrate(system, z0, 1.5, 10.0, rtol=1e-8, atol=1e-10, events=[never, ball])
    assert sol.status.tolist() == [int(Status.EVENT)] * 2
    assert sol.event.tolist() == [1, 1]
    assert float(sol.t[0]) == 1.5 and int(sol.n_steps[0]) == 0
    assert torch.equal(sol.z[0], z0[0])
    assert float(sol.t[1]) > 1.5 and int(sol.n_steps[1]) > 0
    # an event sees real (not reversed) time
    seen = []
    spy = Event("spy", lambda t, z, st: seen.append(t.clone()) or torch.zeros(z.shape[0], dtype=torch.bool))
    integrate(system, z0, 3.0, 1.0, rtol=1e-6, atol=1e-8, events=[spy])
    ts = torch.cat(seen)
    assert float(ts.max()) == 3.0 and float(ts.min()) == 1.0


# ----------------------------------------------------------------------------- dense output
def test_t_eval_matches_scipy_forward_and_reverse():
    system, f_np, z0, _ = SYSTEMS["vdp"]
    te = np.linspace(0.0, 5.0, 11)
    sol = integrate(system, z0, 0.0, 5.0, rtol=1e-10, atol=1e-12, t_eval=te)
    assert sol.z_eval.shape == (3, 11, 2)
    np.testing.assert_array_equal(sol.t_eval.numpy(), te)
    ref = _scipy(f_np, z0, 0.0, 5.0, t_eval=te)
    np.testing.assert_allclose(sol.z_eval.numpy(), ref, rtol=0, atol=1e-6)
    assert torch.equal(sol.z_eval[:, 0], torch.as_tensor(z0))        # t0 itself
    torch.testing.assert_close(sol.z_eval[:, -1], sol.z, rtol=0, atol=1e-12)  # t1 itself
    # reverse time (damped pendulum, stable backwards over this span), t_eval descending
    system, f_np, _, _ = SYSTEMS["pendulum"]
    z0 = np.array([[1.0, 0.0], [-0.3, -1.0]])
    ter = te[::-1].copy()
    back = integrate(system, z0, 5.0, 0.0, rtol=1e-10, atol=1e-12, t_eval=ter)
    np.testing.assert_array_equal(back.t_eval.numpy(), ter)
    refb = _scipy(f_np, z0, 5.0, 0.0, t_eval=ter)
    assert (back.status == Status.FINISHED).all()
    np.testing.assert_allclose(back.z_eval.numpy(), refb, rtol=0, atol=1e-6)


def test_t_eval_rk4_dense_output():
    system, f_np, z0, _ = SYSTEMS["pendulum"]
    te = np.array([0.013, 0.5, 1.2345, 2.0])
    sol = integrate(system, z0, 0.0, 2.0, method="rk4", dt=5e-3, t_eval=te)
    np.testing.assert_allclose(sol.z_eval.numpy(), _scipy(f_np, z0, 0.0, 2.0, t_eval=te), rtol=0, atol=1e-6)


def test_t_eval_nan_after_stop():
    system = ODESystem(lambda t, x: x ** 2, 1, [0], [-2], [2])
    te = np.linspace(0.0, 2.0, 9)  # steps of 0.25
    sol = integrate(system, [[1.0], [-1.0]], 0.0, 2.0, rtol=1e-10, atol=1e-12, t_eval=te)
    assert [Status(int(s)) for s in sol.status] == [Status.ESCAPED, Status.FINISHED]
    t_stop = float(sol.t[0])
    before = te <= t_stop
    assert before.sum() == 4  # 0, .25, .5, .75 < 5/6 < 1
    np.testing.assert_allclose(sol.z_eval[0, before, 0].numpy(), 1 / (1 - te[before]), rtol=1e-6)
    assert torch.isnan(sol.z_eval[0, ~before]).all()
    np.testing.assert_allclose(sol.z_eval[1, :, 0].numpy(), -1 / (1 + te), rtol=1e-6)


def test_t_eval_validation():
    system, _, z0, _ = SYSTEMS["vdp"]
    kw = dict(rtol=1e-6, atol=1e-8)
    with pytest.raises(ValueError, match="monotone"):
        integrate(system, z0, 0.0, 1.0, t_eval=[0.0, 0.6, 0.5], **kw)
    with pytest.raises(ValueError, match="monotone"):
        integrate(system, z0, 1.0, 0.0, t_eval=[0.0, 0.5, 1.0], **kw)  # ascending in reverse time
    with pytest.raises(ValueError, match="non-empty"):
        integrate(system, z0, 0.0, 1.0, t_eval=[], **kw)
    with pytest.raises(ValueError, match=r"inside \[t0, t1\]"):
        integrate(system, z0, 0.0, 1.0, t_eval=[0.0, 1.5], **kw)
    with pytest.raises(ValueError, match=r"inside \[t0, t1\]"):
        integrate(system, z0, 0.0, 1.0, t_eval=[-0.1, 0.5], **kw)
    with pytest.raises(ValueError, match=r"inside \[t0, t1\]"):
        integrate(system, z0, 1.0, 0.0, t_eval=[1.2, 0.5], **kw)


def test_t_eval_before_a_samples_own_t0_is_nan():
    system = ODESystem(lambda t, x: -x, 1, [0], [-2], [2])
    sol = integrate(system, [[1.0], [1.0]], [0.0, 0.5], 1.0, rtol=1e-10, atol=1e-12, t_eval=[0.0, 0.25, 0.5, 1.0])
    np.testing.assert_allclose(sol.z_eval[0, :, 0].numpy(), np.exp(-np.array([0.0, 0.25, 0.5, 1.0])), rtol=1e-7)
    np.testing.assert_allclose(sol.z_eval[1, 2:, 0].numpy(), [1.0, math.exp(-0.5)], rtol=1e-7)
    assert torch.isnan(sol.z_eval[1, :2]).all()  # the trajectory of sample 1 starts at t = 0.5


def test_many_output_times_within_one_step_and_t_eval_rows():
    """A loose tolerance takes steps that each hold dozens of output times: each is the step's cubic Hermite
    interpolant (exp(-t) to the loose tolerance); ``t_eval_rows`` records only the rows it names."""
    system = ODESystem(lambda t, x: -x, 1, [0], [-2], [2])
    te = np.linspace(0.0, 4.0, 2001)
    z0 = [[1.0], [0.5], [-1.0]]
    sol = integrate(system, z0, 0.0, 4.0, rtol=1e-4, atol=1e-8, t_eval=te)
    assert int(sol.n_steps.max()) < 100  # so 20+ outputs a step
    np.testing.assert_allclose(sol.z_eval[:, :, 0].numpy(), np.array(z0) * np.exp(-te), rtol=0, atol=1e-3)
    some = integrate(system, z0, 0.0, 4.0, rtol=1e-4, atol=1e-8, t_eval=te, t_eval_rows=[True, False, True])
    assert torch.equal(some.z_eval[[0, 2]], sol.z_eval[[0, 2]]) and torch.isnan(some.z_eval[1]).all()
    assert torch.equal(some.z, sol.z)
    with pytest.raises(ValueError, match="t_eval_rows must have one entry per sample"):
        integrate(system, z0, 0.0, 4.0, rtol=1e-4, atol=1e-8, t_eval=te, t_eval_rows=[True])


# ----------------------------------------------------------------------------- stages
class _Staged(ODESystem):
    """x' = +x before the switch, x' = -x after; the switch doubles x (and reverse halves it)."""

    n_stages = 2
    switch_times = (0.5,)

    def __init__(self):
        super().__init__(lambda t, x: x, 1, [0.0], [-10.0], [10.0], name="staged")
        self.jumps = []

    def rhs(self, t, x, stage):
        return torch.where((stage == 0).unsqueeze(1), x, -x)

    def jump(self, x, t, old, new):
        self.jumps.append((t.clone(), old.clone(), new.clone()))
        return torch.where((new > old).unsqueeze(1), 2 * x, x / 2)


@pytest.mark.parametrize("method,kw", [("dopri5", dict(rtol=1e-11, atol=1e-13)), ("tsit5", dict(rtol=1e-11, atol=1e-13)),
                                       ("rk4", dict(dt=0.3))])
def test_stages_land_on_switch_and_jump(method, kw):
    system = _Staged()
    times = []
    spy = Event("spy", lambda t, z, st: times.extend(zip(t.tolist(), st.tolist())) or torch.zeros_like(t, dtype=torch.bool))
    x0 = np.array([[1.0], [-0.5]])
    sol = integrate(system, x0, 0.0, 1.0, method=method, events=[spy], **kw)
    assert (sol.status == Status.FINISHED).all() and sol.stage.tolist() == [1, 1]
    tol = 1e-9 if method != "rk4" else 1e-4
    np.testing.assert_allclose(sol.z.numpy(), 2 * x0, rtol=tol)
    # the switch is an accepted point, in the new stage, hit exactly; the jump was called there once per sample
    assert (0.5, 1) in times and all(st == (0 if t < 0.5 else 1) for t, st in times)
    assert len(system.jumps) == 1 and torch.equal(system.jumps[0][0], torch.full((2,), 0.5, dtype=F64))
    if method == "rk4":
        assert sorted({t for t, _ in times}) == pytest.approx([0.0, 0.3, 0.5, 0.8, 1.0], abs=1e-15)
    # reverse: from 1 back to 0 the jump halves
    back = integrate(system, x0, 1.0, 0.0, method=method, **kw)
    assert back.stage.tolist() == [0, 0]
    np.testing.assert_allclose(back.z.numpy(), x0 / 2, rtol=tol)


def test_per_sample_switch_times():
    system = _Staged()
    x0 = np.array([[1.0], [1.0], [1.0]])
    s = np.array([[0.5], [0.25], [0.9]])
    sol = integrate(system, x0, 0.0, 1.0, rtol=1e-11, atol=1e-13, switch_times=s)
    np.testing.assert_allclose(sol.z[:, 0].numpy(), 2 * np.exp(2 * s[:, 0] - 1), rtol=1e-9)
    # a (K-1,) vector applies to all samples; a switch outside the span is never reached
    one = integrate(system, x0, 0.0, 1.0, rtol=1e-11, atol=1e-13, switch_times=[2.0])
    np.testing.assert_allclose(one.z[:, 0].numpy(), math.e, rtol=1e-9)
    assert one.stage.tolist() == [0, 0, 0]
    # starting after the switch: stage 1 from the start
    late = integrate(system, x0, 0.6, 1.0, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(late.z[:, 0].numpy(), math.exp(-0.4), rtol=1e-9)
    for bad in (np.zeros((3, 2)), np.zeros((2, 1)), np.zeros((1, 1, 1))):
        with pytest.raises(ValueError, match="switch_times must have shape"):
            integrate(system, x0, 0.0, 1.0, rtol=1e-6, atol=1e-8, switch_times=bad)


def _restart_switches(stage_reported, s=0.5):
    """switch_times that make a forward restart at s begin in the stage the previous run reported."""
    return [np.nextafter(s, np.inf)] if stage_reported == 0 else None


def test_chaining_across_a_switch_with_the_stage_carried():
    """A restart at a switch that begins in the stage the first run reported continues exactly."""
    system = _Staged()
    x0 = [[1.0]]
    kw = dict(rtol=1e-11, atol=1e-13)
    whole = integrate(system, x0, 0.0, 1.0, **kw)
    first = integrate(system, x0, 0.0, 0.5, **kw)
    assert torch.equal(first.t, torch.tensor([0.5], dtype=F64))
    assert first.stage.tolist() in ([0], [1])
    st = _restart_switches(int(first.stage[0]))
    second = integrate(system, first.z, 0.5, 1.0, switch_times=st, **kw)
    torch.testing.assert_close(second.z, whole.z, rtol=1e-9, atol=0)


def test_chaining_across_a_switch_plain():
    system = _Staged()
    kw = dict(rtol=1e-11, atol=1e-13)
    whole = integrate(system, [[1.0]], 0.0, 1.0, **kw)
    first = integrate(system, [[1.0]], 0.0, 0.5, **kw)
    second = integrate(system, first.z, 0.5, 1.0, **kw)
    torch.testing.assert_close(second.z, whole.z, rtol=1e-9, atol=0)


# ----------------------------------------------------------------------------- validation
def test_argument_validation():
    system, _, z0, _ = SYSTEMS["vdp"]
    kw = dict(rtol=1e-6, atol=1e-8)
    with pytest.raises(ValueError, match="same direction"):
        integrate(system, z0, 0.0, [1.0, -1.0, 1.0], **kw)
    with pytest.raises(ValueError, match="needs explicit rtol and atol"):
        integrate(system, z0, 0.0, 1.0, method="dopri5", rtol=1e-6)
    with pytest.raises(ValueError, match="needs explicit rtol and atol"):
        integrate(system, z0, 0.0, 1.0, method="tsit5", atol=1e-6)
    with pytest.raises(ValueError, match="method must be one of"):
        integrate(system, z0, 0.0, 1.0, method="euler", **kw)
    with pytest.raises(ValueError, match="positive step dt"):
        integrate(system, z0, 0.0, 1.0, method="rk4")
    with pytest.raises(ValueError, match="positive step dt"):
        integrate(system, z0, 0.0, 1.0, method="rk4", dt=-0.1)
    with pytest.raises(ValueError, match="rtol must lie in"):
        integrate(system, z0, 0.0, 1.0, rtol=0.0, atol=1e-8)
    with pytest.raises(ValueError, match="max_steps must be positive"):
        integrate(system, z0, 0.0, 1.0, max_steps=0, **kw)
    with pytest.raises(ValueError, match=r"z0 must have shape \(batch, 2\)"):
        integrate(system, np.zeros((3, 3)), 0.0, 1.0, **kw)
    with pytest.raises(ValueError, match=r"z0 must have shape"):
        integrate(system, np.zeros((2, 2, 2)), 0.0, 1.0, **kw)
    bad = z0.copy()
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match=r"z0\[1, 0\] is nan"):
        integrate(system, bad, 0.0, 1.0, **kw)
    bad[1, 0] = np.inf
    with pytest.raises(ValueError, match=r"z0\[1, 0\] is inf"):
        integrate(system, bad, 0.0, 1.0, **kw)
    with pytest.raises(ValueError, match="z0 must be numeric"):
        integrate(system, [["a", "b"]], 0.0, 1.0, **kw)
    with pytest.raises(ValueError, match=r"t1 must be a scalar or have one entry per sample \(3\)"):
        integrate(system, z0, 0.0, [1.0, 2.0], **kw)
    with pytest.raises(ValueError, match="t0 must be finite"):
        integrate(system, z0, float("nan"), 1.0, **kw)
    # a single point (dim,) is a batch of one
    one = integrate(system, z0[0], 0.0, 1.0, **kw)
    assert one.z.shape == (1, 2)


def test_odesystem_validation():
    f = lambda t, x: x  # noqa: E731
    with pytest.raises(ValueError, match="callable"):
        ODESystem(3, 1, [0], [-1], [1])
    with pytest.raises(ValueError, match="dim must be a positive integer"):
        ODESystem(f, 0, [], [], [])
    with pytest.raises(ValueError, match="equilibrium must have 2 entries"):
        ODESystem(f, 2, [0], [-1, -1], [1, 1])
    with pytest.raises(ValueError, match=r"upper\[1\] = -2.0 must exceed lower\[1\]"):
        ODESystem(f, 2, [0, 0], [-1, -1], [1, -2])
    with pytest.raises(ValueError, match=r"the box is flat in coordinate 1 \(lower = upper = -1;.*cut it with a slice"):
        ODESystem(f, 2, [0, 0], [-1, -1], [1, -1])
    with pytest.raises(ValueError, match="outside the domain box"):
        ODESystem(f, 2, [0, 5], [-1, -1], [1, 1])
    with pytest.raises(ValueError, match="escape box must contain the domain box"):
        ODESystem(f, 1, [0], [-1], [1], escape=([-0.5], [2]))
    with pytest.raises(ValueError, match=r"f\(equilibrium\) = \[0.5, 0.0\] is not 0 \(\|f_1\| = 0.5"):
        ODESystem(f, 2, [0.5, 0], [-1, -1], [1, 1])          # x' = x rests at 0, not at 0.5
    assert ODESystem(f, 2, [0.5, 0], [-1, -1], [1, 1], fixed_point=False).z0[0] == 0.5   # a start point
    assert ODESystem(f, 40, np.zeros(40), -np.ones(40), np.ones(40)).dim == 40   # the check never forms all 2^d corners
    with pytest.raises(ValueError, match=r"dtype torch.float32 \(the input x was torch.float64"):
        ODESystem(lambda t, x: x.float(), 2, [0, 0], [-1, -1], [1, 1])
    s = ODESystem(f, 2, [0, 0], [-1, -2], [1, 2])
    np.testing.assert_array_equal(s.escape_lower, [-3, -6])
    np.testing.assert_array_equal(s.escape_upper, [3, 6])
    assert s.labels == ("x1 [-]", "x2 [-]")
    with pytest.raises(ValueError, match=r"z\[1\] = .* lies outside the domain box"):
        s.check_domain(torch.tensor([[0.0, 0.0], [0.0, 3.0]], dtype=F64))


# ----------------------------------------------------------------------------- step-size control
def test_error_norm_and_controller():
    from solvers.ode.controller import StepController, error_norm, initial_step

    err = torch.tensor([[1e-6, -2e-6], [0.0, 0.0]], dtype=F64)
    x0 = torch.tensor([[1.0, -3.0], [1.0, 1.0]], dtype=F64)
    x1 = torch.tensor([[2.0, 0.5], [1.0, 1.0]], dtype=F64)
    en = error_norm(err, x0, x1, rtol=1e-3, atol=1e-4)
    scale = np.array([1e-4 + 1e-3 * 2.0, 1e-4 + 1e-3 * 3.0])
    want = math.sqrt(np.mean((np.array([1e-6, -2e-6]) / scale) ** 2))
    assert float(en[0]) == pytest.approx(want, rel=1e-14) and float(en[1]) == 0.0
    assert torch.equal(x0, torch.tensor([[1.0, -3.0], [1.0, 1.0]], dtype=F64))  # inputs untouched

    ctrl = StepController(rtol=1e-6, atol=1e-9)
    h = torch.full((6,), 0.1, dtype=F64)
    e = torch.tensor([0.5, 1.0, 1.0001, 1e4, 1e-20, float("nan")], dtype=F64)
    accept, h_next, prev = ctrl.adapt(h, e)
    assert accept.tolist() == [True, True, False, False, True, False]
    assert prev is None  # integral control remembers nothing
    fac = (h_next / h).tolist()
    assert fac[0] == pytest.approx(0.9 * 0.5 ** -0.2, rel=1e-14)
    assert fac[1] == pytest.approx(0.9, rel=1e-14)
    assert fac[2] == pytest.approx(0.9 * 1.0001 ** -0.2, rel=1e-14) and fac[2] <= 1.0
    assert fac[3] == pytest.approx(0.2) and fac[4] == pytest.approx(10.0) and fac[5] == pytest.approx(0.2)
    # never grow after a rejection, even if the formula would
    loose = StepController(rtol=1e-6, atol=1e-9, safety=2.0)
    acc, hn, _ = loose.adapt(torch.tensor([0.1], dtype=F64), torch.tensor([1.5], dtype=F64))
    assert not bool(acc[0]) and float(hn[0]) <= 0.1
    # PI control (Hairer & Wanner): factor = safety * err**(0.75 beta - 1/order) * err_prev**beta
    pi = StepController(rtol=1e-6, atol=1e-9, beta=0.04)
    h2 = torch.full((3,), 0.1, dtype=F64)
    e2 = torch.tensor([0.5, 0.5, 2.0], dtype=F64)
    acc, hn, prev = pi.adapt(h2, e2, torch.tensor([1e-4, 0.8, 0.8], dtype=F64))
    assert acc.tolist() == [True, True, False]
    assert float(hn[0] / h2[0]) == pytest.approx(min(10.0, 0.9 * 0.5 ** (0.03 - 0.2) * 1e-4 ** 0.04), rel=1e-14)
    assert float(hn[1] / h2[1]) == pytest.approx(0.9 * 0.5 ** (0.03 - 0.2) * 0.8 ** 0.04, rel=1e-14)
    assert float(hn[2] / h2[2]) == pytest.approx(0.9 * 2.0 ** -0.2, rel=1e-14)  # rejected: integral factor
    # the error to remember: each accepted step's (at least 1e-4); a rejected one keeps its previous
    assert prev.tolist() == pytest.approx([0.5, 0.5, 0.8], rel=1e-14)
    _, _, start = pi.adapt(h, e)  # without a previous error: 1e-4, as at the start
    assert start.tolist() == pytest.approx([0.5, 1.0, 1e-4, 1e-4, 1e-4, 1e-4], rel=1e-14)
    for bad in (dict(rtol=0.0, atol=1e-9), dict(rtol=1e-6, atol=1.0), dict(rtol=-1.0, atol=1e-9)):
        with pytest.raises(ValueError, match="must lie in"):
            StepController(**bad)

    f = lambda t, x: torch.stack([x[:, 1], -x[:, 0]], 1)  # noqa: E731
    x = torch.tensor([[1.0, 0.0], [0.0, 0.0]], dtype=F64)
    t = torch.zeros(2, dtype=F64)
    h0 = initial_step(f, t, x, f(t, x), 5, 1e-6, 1e-9, torch.full((2,), 0.05, dtype=F64))
    assert torch.isfinite(h0).all() and (h0 > 0).all() and (h0 <= 0.05).all()
    assert float(h0[1]) == pytest.approx(1e-6)  # a rest point: the fallback starting step


def test_tolerance_is_met():
    """The global error tracks the tolerance: no more than a modest multiple of rtol * |x|."""
    system, f_np, z0, _ = SYSTEMS["pendulum"]
    ref = _scipy(f_np, z0, 0.0, 5.0)
    for rtol in (1e-5, 1e-7):
        sol = integrate(system, z0, 0.0, 5.0, rtol=rtol, atol=rtol)
        err = np.abs(sol.z.numpy() - ref).max()
        assert err < 20 * rtol, (rtol, err)
        assert int(sol.n_rejected.sum()) < int(sol.n_steps.sum())


# ----------------------------------------------------------------------------- DOP853
def test_dop853_error_norm_is_hairers():
    """The pair (err5, err3) combines as scipy's DOP853 (Hairer's dop853.f) combines it."""
    from solvers.ode.controller import error_norm

    rng = np.random.default_rng(0)
    h = 0.3
    e5, e3 = rng.normal(size=(2, 4, 3)) * 1e-6
    x0, x1 = rng.normal(size=(2, 4, 3))
    rtol, atol = 1e-6, 1e-8
    got = error_norm((torch.tensor(h * e5), torch.tensor(h * e3)), torch.tensor(x0), torch.tensor(x1), rtol, atol)
    scale = atol + rtol * np.maximum(abs(x0), abs(x1))
    n5, n3 = ((e5 / scale) ** 2).sum(1), ((e3 / scale) ** 2).sum(1)
    want = h * n5 / np.sqrt((n5 + 0.01 * n3) * 3)  # scipy.integrate DOP853._estimate_error_norm
    np.testing.assert_allclose(got.numpy(), want, rtol=1e-13)
    zero = error_norm((torch.zeros(2, 3, dtype=F64),) * 2, torch.ones(2, 3, dtype=F64), torch.ones(2, 3, dtype=F64),
                      rtol, atol)
    assert zero.tolist() == [0.0, 0.0]


def test_dop853_matches_scipy_and_takes_fewer_steps_than_dopri5():
    """Van der Pol at rtol 1e-8: the end state agrees with scipy's DOP853 at 1e-12, the accepted steps with
    scipy's DOP853 count to a few per cent, and DOPRI5 needs at least twice as many."""
    s = ODESystem(_vdp, 2, [0.0, 0.0], [-3.0, -6.0], [3.0, 6.0], escape=None)
    z0 = torch.tensor([[2.0, 0.0], [0.5, -1.0]], dtype=F64)
    ours = integrate(s, z0, 0.0, 20.0, method="dop853", rtol=1e-8, atol=1e-8)
    five = integrate(s, z0, 0.0, 20.0, method="dopri5", rtol=1e-8, atol=1e-8)
    for i in range(2):
        ref = solve_ivp(_vdp_np, (0.0, 20.0), z0[i].numpy(), method="DOP853", rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ours.z[i].numpy(), ref.y[:, -1], rtol=0, atol=2e-6)
        same = solve_ivp(_vdp_np, (0.0, 20.0), z0[i].numpy(), method="DOP853", rtol=1e-8, atol=1e-8)
        assert abs(int(ours.n_steps[i]) - (len(same.t) - 1)) <= 0.1 * (len(same.t) - 1)
        assert int(five.n_steps[i]) >= 2 * int(ours.n_steps[i])
    assert (ours.status == int(Status.FINISHED)).all()


class _Decay(ODESystem):
    """x' = -a x with the rate ``a`` [1/s] a parameter column of each point: z = [x, a]."""

    n_parameters = 1

    def __init__(self):
        self.seen = []  # the state's width at each call of rhs
        super().__init__(lambda t, z: -z, 2, [0.0, 1.0], [-1.0, 0.5], [1.0, 2.0], name="decay")
        self.seen.clear()

    def rhs(self, t, x, stage, params):
        self.seen.append(x.shape[1])
        return -params * x


def test_parameter_columns_are_passed_to_the_right_hand_side_not_integrated():
    """A point's trailing parameter columns (ODESystem.n_parameters) reach rhs as ``params``, rows with their
    states through the working set's compaction (rows stop at different times); they are not integrated
    and come back unchanged in every output point, dense output and what events see."""
    s = _Decay()
    a = torch.tensor([0.5, 1.0, 2.0, 1.5], dtype=torch.float64)
    z0 = torch.stack([torch.ones(4, dtype=torch.float64), a], 1)
    seen_a = []

    def small(t, z, stage):  # stops each row at its first step past x = 0.2 (at ln(5) / a)
        seen_a.append(z[:, 1].clone())
        return z[:, 0] < 0.2

    sol = integrate(s, z0, 0.0, 10.0, rtol=1e-10, atol=1e-12, t_eval=[0.5, 1.0],
                    events=[Event("small", small)])
    assert set(s.seen) == {1}                                    # the state alone is integrated
    assert (sol.status == int(Status.EVENT)).all() and (sol.t.numpy() >= np.log(5.0) / a.numpy()).all()
    assert len(set(sol.t.tolist())) == 4                         # each row stopped at its own step
    np.testing.assert_allclose(sol.z[:, 0].numpy(), np.exp(-a.numpy() * sol.t.numpy()), rtol=1e-8)
    assert torch.equal(sol.z[:, 1], a)                           # the parameters come back as they went in
    te = np.array([0.5, 1.0])
    ran = te[None, :] <= sol.t.numpy()[:, None]                # outputs after a row stopped stay NaN
    want = np.where(ran, np.exp(-np.outer(a.numpy(), te)), np.nan)
    np.testing.assert_allclose(sol.z_eval[:, :, 0].numpy(), want, rtol=1e-8)
    np.testing.assert_array_equal(sol.z_eval[:, :, 1].numpy(), np.where(ran, a.numpy()[:, None], np.nan))
    assert not ran.all()
    assert all(set(v.tolist()) <= set(a.tolist()) for v in seen_a)
    np.testing.assert_allclose(s.vector_field(z0)[:, 0].numpy(), -a.numpy())
    assert torch.equal(s.vector_field(z0)[:, 1], torch.zeros(4, dtype=torch.float64))
