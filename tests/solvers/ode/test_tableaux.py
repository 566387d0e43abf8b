"""Tableaux (consistency, Butcher order conditions) and the one-step kernel's local order."""

import math

import numpy as np
import pytest
import torch

from solvers.ode.tableaux import DOP853, DOPRI5, METHODS, RK4, TSIT5, rk_step

ALL = [DOPRI5, TSIT5, RK4]
ADAPTIVE = [DOPRI5, TSIT5]


def _A(tab):
    s = tab.stages
    A = np.zeros((s, s))
    for i, row in enumerate(tab.a):
        assert len(row) == i, f"{tab.name}: row {i} of a must have {i} entries"
        A[i, :i] = row
    return A


# --------------------------------------------------------------------- rooted trees
def _trees(n, _memo={}):
    """Rooted trees with n nodes, each a sorted tuple of child trees."""
    if n in _memo:
        return _memo[n]
    if n == 1:
        out = [()]
    else:
        res = set()

        def gen(rem, acc):
            if rem == 0:
                res.add(tuple(sorted(acc)))
                return
            for k in range(1, rem + 1):
                for t in _trees(k):
                    gen(rem - k, acc + [t])

        gen(n - 1, [])
        out = sorted(res)
    _memo[n] = out
    return out


def _gamma(t):
    g = 1 + sum(_order(c) for c in t)
    for c in t:
        g *= _gamma(c)
    return g


def _order(t):
    return 1 + sum(_order(c) for c in t)


def _weights(t, A):
    v = np.ones(A.shape[0])
    for c in t:
        v = v * (A @ _weights(c, A))
    return v


def _max_residual(b, A, n):
    return max(abs(b @ _weights(t, A) - 1.0 / _gamma(t)) for t in _trees(n))


def test_tree_counts():
    # A000081: 1, 1, 2, 4, 9, 20 rooted trees of order 1..6
    assert [len(_trees(n)) for n in range(1, 7)] == [1, 1, 2, 4, 9, 20]


@pytest.mark.parametrize("tab", ALL, ids=lambda t: t.name)
def test_tableau_consistency(tab):
    A = _A(tab)
    assert len(tab.b) == tab.stages
    np.testing.assert_allclose(A.sum(1), tab.c, rtol=0, atol=1e-14)
    assert sum(tab.b) == pytest.approx(1.0, abs=1e-14)
    assert tab.c[0] == 0.0
    if tab.b_err is not None:
        assert len(tab.b_err) == tab.stages
        assert abs(sum(tab.b_err)) < 1e-14
        assert max(abs(e) for e in tab.b_err) > 1e-3  # not all zero
    if tab.fsal:
        # the last stage is evaluated at the new point: its a-row is b
        assert tuple(tab.a[-1]) + (0.0,) == tuple(tab.b)
        assert tab.c[-1] == 1.0


def test_methods_registry():
    assert set(METHODS) == {"dopri5", "tsit5", "dop853", "rk4"}
    assert METHODS["dopri5"] is DOPRI5 and METHODS["tsit5"] is TSIT5 and METHODS["rk4"] is RK4
    assert METHODS["dop853"] is DOP853
    assert DOPRI5.adaptive and TSIT5.adaptive and DOP853.adaptive and not RK4.adaptive
    assert (DOPRI5.stages, TSIT5.stages, DOP853.stages, RK4.stages) == (7, 7, 13, 4)


def test_dop853_is_eighth_order_with_fifth_and_third_order_estimates():
    """b meets the order conditions to 8 (not 9); b - b_err to 5 and b - b_err3 to 3, the two embedded
    methods of Hairer's error estimate (checked on every rooted tree, as above)."""
    tab = DOP853
    A, b = _A(tab), np.array(tab.b)
    np.testing.assert_allclose(A.sum(1), tab.c, rtol=0, atol=1e-14)
    assert tab.fsal and tuple(tab.a[-1]) + (0.0,) == tuple(tab.b) and tab.c[-1] == 1.0
    for weights, order in ((b, 8), (b - np.array(tab.b_err), 5), (b - np.array(tab.b_err3), 3)):
        for n in range(1, order + 1):
            assert _max_residual(weights, A, n) < 1e-13
        assert _max_residual(weights, A, order + 1) > 1e-5


def test_dop853_one_step_local_orders():
    """One step's error ~ h^9; the fifth- and third-order estimates ~ h^6 and h^4."""
    x0 = torch.tensor([[1.0, 0.3]], dtype=torch.float64)
    t = torch.zeros(1, dtype=torch.float64)
    hs = np.array([0.8, 0.4, 0.2, 0.1])
    loc, e5, e3 = [], [], []
    for h in hs:
        xn, (err5, err3), fn = rk_step(DOP853, _osc, t, x0, torch.tensor([h], dtype=torch.float64), _osc(t, x0))
        loc.append(np.linalg.norm(xn[0].numpy() - _exact(x0[0].numpy(), h)))
        e5.append(float(err5.norm()))
        e3.append(float(err3.norm()))
        assert torch.equal(fn, _osc(t + h, xn))
    assert 8.5 <= _slope(hs, loc) <= 9.5
    assert 5.6 <= _slope(hs, e5) <= 6.4
    assert 3.6 <= _slope(hs, e3) <= 4.4


@pytest.mark.parametrize("tab", ALL, ids=lambda t: t.name)
def test_order_conditions(tab):
    """b satisfies every order condition up to tab.order and fails one of the next order."""
    A, b = _A(tab), np.array(tab.b)
    for n in range(1, tab.order + 1):
        assert _max_residual(b, A, n) < 1e-13, f"{tab.name}: order-{n} condition violated"
    assert _max_residual(b, A, tab.order + 1) > 1e-5


@pytest.mark.parametrize("tab", ADAPTIVE, ids=lambda t: t.name)
def test_embedded_is_fourth_order(tab):
    A = _A(tab)
    b_hat = np.array(tab.b) - np.array(tab.b_err)
    for n in range(1, 5):
        assert _max_residual(b_hat, A, n) < 1e-13
    assert _max_residual(b_hat, A, 5) > 1e-5


# --------------------------------------------------------------------- the kernel
def _osc(t, x):
    return torch.stack([x[:, 1], -x[:, 0]], 1)


def _exact(x0, h):
    c, s = math.cos(h), math.sin(h)
    return np.array([c * x0[0] + s * x0[1], -s * x0[0] + c * x0[1]])


def _slope(hs, errs):
    return float(np.polyfit(np.log(hs), np.log(errs), 1)[0])


@pytest.mark.parametrize("tab", ALL, ids=lambda t: t.name)
def test_local_order_one_step(tab):
    """One step's error ~ h^(p+1); the embedded estimate ~ h^p (lower order + 1 = 5)."""
    x0 = torch.tensor([[1.0, 0.3]], dtype=torch.float64)
    t = torch.zeros(1, dtype=torch.float64)
    hs = np.array([0.2, 0.1, 0.05, 0.025])
    loc, est = [], []
    for h in hs:
        xn, err, fn = rk_step(tab, _osc, t, x0, torch.tensor([h], dtype=torch.float64), _osc(t, x0))
        loc.append(np.linalg.norm(xn[0].numpy() - _exact(x0[0].numpy(), h)))
        if tab.adaptive:
            est.append(float(err.norm()))
            # FSAL: f_new is f at the new point, bit for bit
            assert torch.equal(fn, _osc(t + h, xn))
        else:
            assert err is None and fn is None
    p = tab.order
    assert p + 1 - 0.3 <= _slope(hs, loc) <= p + 1 + 0.3
    if tab.adaptive:
        assert 4.7 <= _slope(hs, est) <= 5.3
        # the estimate is of the size of the 4th-order method's error, so bigger than the true one
        assert all(e > l for e, l in zip(est, loc))


@pytest.mark.parametrize("tab", ALL, ids=lambda t: t.name)
def test_step_is_per_sample(tab):
    """Each row uses its own h and t, and rows do not mix."""
    def f(t, x):
        return torch.stack([x[:, 1] + t, -x[:, 0]], 1)

    x = torch.tensor([[1.0, 0.0], [0.2, -0.5], [3.0, 1.0]], dtype=torch.float64)
    t = torch.tensor([0.0, 1.0, -2.0], dtype=torch.float64)
    h = torch.tensor([0.1, 0.01, 0.3], dtype=torch.float64)
    xn, err, _ = rk_step(tab, f, t, x, h, f(t, x))
    for i in range(3):
        xi, ei, _ = rk_step(tab, f, t[i:i + 1], x[i:i + 1], h[i:i + 1], f(t[i:i + 1], x[i:i + 1]))
        torch.testing.assert_close(xn[i:i + 1], xi, rtol=1e-15, atol=1e-15)
        if err is not None:
            torch.testing.assert_close(err[i:i + 1], ei, rtol=1e-15, atol=1e-15)


@pytest.mark.parametrize("tab", ALL, ids=lambda t: t.name)
def test_exact_for_polynomial_in_t(tab):
    """x' = t^3 (a quadrature): order >= 4 methods integrate it exactly in one step."""
    def f(t, x):
        return (t ** 3).unsqueeze(1).expand_as(x).clone()

    x = torch.zeros((1, 1), dtype=torch.float64)
    t = torch.tensor([0.5], dtype=torch.float64)
    h = torch.tensor([0.7], dtype=torch.float64)
    xn, err, _ = rk_step(tab, f, t, x, h, f(t, x))
    assert float(xn[0, 0]) == pytest.approx((1.2 ** 4 - 0.5 ** 4) / 4, rel=1e-14)
