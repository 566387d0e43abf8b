"""The compiled engine's step (solvers.plant.compiled): its row form against the fused right-hand
side and the eager step, the per-sample pivoting solve against LAPACK, and, compiled, the same
labels as the eager engine."""

import warnings

import numpy as np
import pytest
import torch

from solvers import label_details, lyapunov_ellipsoid, seed_case
from solvers.ode.controller import error_norm
from solvers.plant.engines import select_rhs
from solvers.plant.fused import FusedPlantRHS
from solvers.plant.compiled import RowsPlantRHS, _step_rows, solve_rows
from solvers.plant.model import PlantSystem
from solvers.ode.tableaux import DOPRI5, RK4, TSIT5, rk_step

from test_fused import SYSTEMS, _random_inputs  # noqa: E402  (tests/solvers/plant is on the path)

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


@pytest.mark.slow
def test_compiled_engine_gives_the_eager_labels():
    """Compiled for real: the labels and statuses of the eager engine, times to region to 1e-8 s; then
    a call with other settings and a lone point, neither compiled anew."""
    case = seed_case()
    z = np.random.default_rng(21).uniform(PlantSystem(case).lower, PlantSystem(case).upper, size=(3000, 4))
    eager_system = PlantSystem(case, engine="fused")
    ell = lyapunov_ellipsoid(eager_system)
    ref = label_details(eager_system, z, case.horizon, "tlroa", ellipsoid=ell)
    system = PlantSystem(case, engine="compiled")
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
    import solvers.plant.compiled as compiled
    from torch._dynamo.utils import counters

    assert not compiled._failed  # the compiled loop did run
    # a new call (new event objects, another horizon and tolerance, a lone point) compiles nothing anew
    graphs = counters["stats"]["unique_graphs"]
    calls = _spy_on_loop(system)
    again = label_details(system, z[:500], 10.0, "roa", ellipsoid=ell, rtol=1e-6, atol=1e-6)
    lone = label_details(system, z[:1], case.horizon, "tlroa", ellipsoid=ell)
    assert counters["stats"]["unique_graphs"] == graphs and not compiled._failed
    assert calls and min(calls) == 1
    eager_system = PlantSystem(case, engine="fused")
    np.testing.assert_array_equal(again.labels, label_details(eager_system, z[:500], 10.0, "roa", ellipsoid=ell,
                                                              rtol=1e-6, atol=1e-6).labels)
    assert lone.labels[0] == ref.labels[0]


def _spy_on_loop(system) -> list:
    """The batch sizes the compiled engine's loop of ``system`` is called with, from now on."""
    kernel = system.rk_kernel(DOPRI5)
    loop, calls = kernel.loop, []
    kernel.loop = lambda *a, **k: calls.append(a[0].shape[0]) or loop(*a, **k)
    return calls


def _uncompiled_loop(monkeypatch):
    """The compiled engine with its loop functions run as they are, uncompiled (same rules, no compiler)."""
    import solvers.plant.compiled as compiled

    init = compiled.CompiledStep.__init__

    def plain(self, rhs, tab):
        init(self, rhs, tab)
        self._propose, self._settle = compiled._loop_body(rhs, tab)

    monkeypatch.setattr(compiled.CompiledStep, "__init__", plain)
    monkeypatch.setattr(compiled, "_failed", [])


def _both_loops(monkeypatch, name, z, t1, **kw):
    """integrate() of the same points in the eager loop (fused engine) and in the compiled engine's loop."""
    from solvers.ode.integrator import integrate
    from solvers.region.labels import region_event

    out = {}
    box = kw.pop("escape_box", None)
    for engine in ("fused", "compiled"):
        system = PlantSystem(SYSTEMS[name].case, engine=engine)
        if box is not None:
            system.escape_lower, system.escape_upper = box
        ell = lyapunov_ellipsoid(system)
        events = (region_event(system, ell), *system.label_events(ell, abs(t1)))
        if engine == "compiled":
            calls = _spy_on_loop(system)
        out[engine] = integrate(system, z, 0.0, t1, rtol=1e-6, atol=1e-6, events=events, **kw)
    return out["fused"], out["compiled"], len(calls)


def _assert_same_solution(ref, got):
    np.testing.assert_array_equal(got.status.numpy(), ref.status.numpy())
    np.testing.assert_array_equal(got.event.numpy(), ref.event.numpy())
    for field in ("n_steps", "n_rejected", "n_rhs"):
        np.testing.assert_array_equal(getattr(got, field).numpy(), getattr(ref, field).numpy(), err_msg=field)
    torch.testing.assert_close(got.t, ref.t, rtol=0, atol=1e-9)
    # the two forms sum the coefficients' products in other orders (BLAS, and one by one): a difference
    # of round-off per step, which a 2.25 s run through pole slips grows to about 1e-8
    torch.testing.assert_close(got.z, ref.z, rtol=1e-7, atol=1e-8)


@pytest.mark.parametrize("name", ["seed", "three-port"])
@pytest.mark.parametrize("scenario", ["events and step limit", "escape box"])
def test_rows_loop_is_the_eager_loop(monkeypatch, name, scenario):
    """Events, an escape box, the step limit and frozen rows: the same statuses, events, counters, and
    end points to round-off as the eager loop, in the loop that the compiled engine compiles."""
    _uncompiled_loop(monkeypatch)
    base = SYSTEMS[name]
    z = np.random.default_rng(2).uniform(base.lower, base.upper, size=(300, base.dim))
    z[:, 1::2] *= 0.7
    if scenario == "escape box":  # on the first angle, three times the domain: slipping trajectories leave it
        lo, hi = np.full(base.dim, -np.inf), np.full(base.dim, np.inf)
        lo[0], hi[0] = 3 * base.lower[0], 3 * base.upper[0]
        kw, want = {"escape_box": (lo, hi)}, {"EVENT", "ESCAPED"}
    else:
        kw, want = {"max_steps": 100}, {"EVENT", "MAX_STEPS"}
    ref, got, calls = _both_loops(monkeypatch, name, z, 2.25, **kw)
    assert calls > 10
    assert want <= set(ref.count()), ref.count()
    if scenario != "escape box":
        assert set(ref.event.tolist()) == {-1, 0, 1, 2}, "each of the three events, and none"
    _assert_same_solution(ref, got)


def test_rows_loop_reverse_time_and_a_lone_sample(monkeypatch):
    """Backward in time, and one sample alone (stepped beside a copy of itself)."""
    _uncompiled_loop(monkeypatch)
    base = SYSTEMS["seed"]
    z = np.random.default_rng(6).uniform(base.lower, base.upper, size=(40, base.dim))
    ref, got, calls = _both_loops(monkeypatch, "seed", z, -0.4)
    assert calls > 0 and bool((ref.t < 0).any())
    _assert_same_solution(ref, got)
    ref, got, calls = _both_loops(monkeypatch, "seed", z[:1], 2.25)
    assert calls > 0
    _assert_same_solution(ref, got)


def test_rows_loop_falls_back_to_the_eager_loop(monkeypatch):
    """A compilation that fails in the middle of a run: one warning, and the eager loop finishes the run."""
    import solvers.plant.compiled as compiled

    _uncompiled_loop(monkeypatch)
    init = compiled.CompiledStep.__init__
    n_calls = []

    def failing_later(self, rhs, tab):
        init(self, rhs, tab)
        propose = self._propose

        def maybe(*args):
            n_calls.append(1)
            if len(n_calls) > 5:
                raise RuntimeError("no C compiler")
            return propose(*args)

        self._propose = maybe

    monkeypatch.setattr(compiled.CompiledStep, "__init__", failing_later)
    base = SYSTEMS["seed"]
    z = np.random.default_rng(9).uniform(base.lower, base.upper, size=(200, base.dim))
    with pytest.warns(RuntimeWarning, match="no C compiler"):
        ref, got, calls = _both_loops(monkeypatch, "seed", z, 2.25)
    assert len(n_calls) == 6 and compiled._failed
    _assert_same_solution(ref, got)
