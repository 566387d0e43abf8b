"""The compiled engine's step (solvers.fused_step): its row form against the fused right-hand
side and the eager step, the per-sample pivoting solve against LAPACK, and, compiled, the same
labels as the eager engine."""

import warnings

import numpy as np
import pytest
import torch

from solvers import label_details, lyapunov_ellipsoid, seed_case
from solvers.controller import error_norm
from solvers.fused import FusedPlantRHS, select_rhs
from solvers.fused_step import RowsPlantRHS, _step_rows, solve_rows
from solvers.plant import PlantSystem
from solvers.runge_kutta import DOPRI5, RK4, TSIT5, rk_step

from test_fast_rhs import SYSTEMS, _random_inputs  # noqa: E402  (tests/solvers is on the path)

F64 = torch.float64
SINGLE = [name for name, s in SYSTEMS.items() if s.n_stages == 1]


def test_single_stage_systems_are_covered():
    assert {"seed", "three-port", "one-port"} <= set(SINGLE)  # n = 2, 3 and 1


@pytest.mark.parametrize("name", SINGLE)
def test_rows_rhs_agrees_with_fused(name):
    system = SYSTEMS[name]
    t, x, stage = _random_inputs(system, 3000, seed=11)
    stage.zero_()
    fused = FusedPlantRHS(system)
    ref = fused(t, x, stage)
    got = torch.stack(RowsPlantRHS(fused)(t, list(x.t().unbind(0))), 1)
    err = ((got - ref).abs() / ref.abs().amax(0)).max().item()
    assert err < 1e-12, f"{name}: relative error {err:.3g}"


def test_rows_rhs_refuses_staged_systems():
    with pytest.raises(ValueError, match="single-stage"):
        RowsPlantRHS(FusedPlantRHS(SYSTEMS["three-port staged"]))
    assert select_rhs(SYSTEMS["three-port staged"], "compiled").rk_kernel(DOPRI5) is None
    assert select_rhs(SYSTEMS["seed"], "compiled").rk_kernel(RK4) is None  # fixed step: no kernel


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_solve_rows_pivots_per_sample(n):
    rng = np.random.default_rng(n)
    B = 500
    M = rng.normal(size=(B, n, n))
    if n > 1:
        M[: B // 2, 0, 0] = 0.0  # a zero leading pivot: without row swaps this fails
        M[B // 4: B // 2, :, 0] *= 1e-12  # a tiny column: the swap must pick the largest entry
        M[B // 4: B // 2, -1, 0] = 1.0
    r = rng.normal(size=(B, n))
    want = np.linalg.solve(M, r[:, :, None])[:, :, 0]
    Mt, rt = torch.as_tensor(M), torch.as_tensor(r)
    got = torch.stack(solve_rows([[Mt[:, k, j] for j in range(n)] for k in range(n)], list(rt.t().unbind(0))), 1)
    np.testing.assert_allclose(got.numpy(), want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


@pytest.mark.parametrize("tab", [DOPRI5, TSIT5], ids=lambda t: t.name)
@pytest.mark.parametrize("d", [1.0, -1.0])
def test_row_step_is_the_eager_step(tab, d):
    """Uncompiled, the row step gives what rk_step and error_norm give on d * f(d * tau, x)."""
    system = SYSTEMS["three-port"]
    t, x, stage = _random_inputs(system, 2000, seed=5)
    stage.zero_()
    fused = FusedPlantRHS(system)

    def F(tau, xx):
        return d * fused(tau * d, xx, stage)

    tau = t.abs()
    h = torch.as_tensor(np.random.default_rng(1).uniform(1e-5, 2e-3, size=len(t)))
    k1 = F(tau, x)
    x_ref, err, f_ref = rk_step(tab, F, tau, x, h, k1)
    en_ref = error_norm(err, x, x_ref, 1e-6, 1e-7)
    one = torch.ones((), dtype=F64)
    X, en, Fn = _step_rows(RowsPlantRHS(fused), tab)(tau, x.t().contiguous(), h, k1.t().contiguous(), one * d,
                                                      one * 1e-6, one * 1e-7)
    torch.testing.assert_close(X.t(), x_ref, rtol=1e-12, atol=1e-10)
    torch.testing.assert_close(Fn.t(), f_ref, rtol=1e-11, atol=1e-8 * f_ref.abs().max().item())
    torch.testing.assert_close(en, en_ref, rtol=1e-7, atol=1e-9)


def test_compiled_engine_gives_the_eager_labels(monkeypatch):
    """Compiled for real: the labels and statuses of the eager engine, times to region to 1e-8 s."""
    case = seed_case()
    z = np.random.default_rng(21).uniform(PlantSystem(case).lower, PlantSystem(case).upper, size=(3000, 4))
    monkeypatch.setenv("WPP_ROA_RHS", "fused")
    eager_system = PlantSystem(case)
    ell = lyapunov_ellipsoid(eager_system)
    ref = label_details(eager_system, z, case.horizon, "tlroa", ellipsoid=ell)
    monkeypatch.setenv("WPP_ROA_RHS", "compiled")
    system = PlantSystem(case)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        got = label_details(system, z, case.horizon, "tlroa", ellipsoid=ell)
    failed = [str(w.message) for w in rec if "Runge-Kutta step failed" in str(w.message)]
    np.testing.assert_array_equal(got.labels, ref.labels)
    np.testing.assert_array_equal(got.status, ref.status)
    fin = np.isfinite(ref.time_to_region)
    np.testing.assert_allclose(got.time_to_region[fin], ref.time_to_region[fin], rtol=0, atol=1e-8)
    if failed:
        pytest.skip(f"compilation unavailable here, the eager step ran: {failed[0]}")
    import solvers.fused_step as fused_step

    assert not fused_step._failed  # the compiled step did run
