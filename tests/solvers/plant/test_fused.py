"""The fused right-hand side (solvers.plant.fused) against the term-by-term one: round-off agreement on
random states (seed case, a 3-port plant, staged ramps, n = 1), identical labels, and the engine
switch with its fallback."""

import math
import warnings

import numpy as np
import pytest
import torch

from anchors import SEED_CCT
from solvers import label_details, lyapunov_ellipsoid, seed_case
from solvers.plant.case import Converter, Network, PlantCase
from solvers.plant.engines import select_rhs
from solvers.plant import fused as fused_module
from solvers.plant.fused import FusedPlantRHS
from solvers.faults.scenario import post_fault_system
from solvers.plant.model import PlantSystem, Stage

F64 = torch.float64


def _three_port() -> PlantCase:
    """The seed plant with a second, smaller turbine group on its own port, and E with a q part."""
    base = seed_case()
    R0, L0 = base.network.R, base.network.L
    R = np.array([[R0[0, 0], R0[0, 1], R0[0, 1]], [R0[1, 0], R0[1, 1], R0[0, 1]], [R0[0, 1], R0[0, 1], 3 * R0[0, 0]]])
    L = np.array([[L0[0, 0], L0[0, 1], L0[0, 1]], [L0[1, 0], L0[1, 1], L0[0, 1]], [L0[0, 1], L0[0, 1], 3 * L0[0, 0]]])
    E = abs(base.network.E[0])
    net = Network.build(R, L, [E * math.cos(0.05)] * 3, [E * math.sin(0.05)] * 3, 3)
    wt, st = base.converters
    wt2 = Converter("WT2", wt.kp, 0.8 * wt.ki, wt.wmax, imax=wt.imax / 4, id=0.9 * wt.id / 4, iq=-0.1 * wt.imax / 4)
    return PlantCase(name="three", frequency=50.0, network=net, converters=(wt, st, wt2))


def _one_port() -> PlantCase:
    base = seed_case()
    net = Network.build(base.network.R[:1, :1], base.network.L[:1, :1], [base.network.E[0].real], [0.0], 1)
    return PlantCase(name="one", frequency=50.0, network=net, converters=base.converters[:1])


def _staged_three(case: PlantCase, engine: str | None = None) -> PlantSystem:
    """A 3-port plant with a ramp stage (all three currents moving) and a final constant stage."""
    n = case.n
    idv = np.array([c.id for c in case.converters])
    iqv = np.array([c.iq for c in case.converters])
    ramp = Stage(case.network, 0.5 * idv, 0.3 * iqv, 0.5 * idv / 0.25, -0.3 * iqv, 0.25)
    last = Stage(case.network, idv, iqv, np.zeros(n), np.zeros(n))
    return PlantSystem(case, [ramp, last], engine=engine)


def _systems(engine: str | None = None):
    """The plants the engines are compared on, each built with ``engine`` (default: the default engine)."""
    seed = seed_case()
    three = _three_port()
    return {
        "seed": PlantSystem(seed, engine=engine),
        "seed post-fault (ramp stages)": post_fault_system(seed, engine=engine),
        "three-port": PlantSystem(three, engine=engine),
        "three-port staged": _staged_three(three, engine),
        "one-port": PlantSystem(_one_port(), engine=engine),
    }


SYSTEMS = _systems()


def _random_inputs(system, B, seed):
    rng = np.random.default_rng(seed)
    z = torch.as_tensor(rng.uniform(system.lower, system.upper, size=(B, system.dim)))
    x = system.to_state(z)
    # u beyond the domain too (deep saturation), and times across and beyond every stage
    x[: B // 4, system.n:] *= 5.0
    t = torch.as_tensor(rng.uniform(-0.1, 1.5, size=B))
    stage = torch.as_tensor(rng.integers(0, system.n_stages, size=B))
    return t, x, stage


@pytest.mark.parametrize("name", list(SYSTEMS))
def test_fused_rhs_agrees_with_elementwise_to_round_off(name):
    system = SYSTEMS[name]
    t, x, stage = _random_inputs(system, 4000, seed=len(name))
    ref = system.rhs_elementwise(t, x, stage)
    got = FusedPlantRHS(system)(t, x, stage)
    assert got.shape == ref.shape and got.dtype == F64 and got.is_contiguous()
    scale = ref.abs().amax(0)  # per component: du/dt of one converter spans orders of magnitude
    err = ((got - ref).abs() / scale).max().item()
    assert err < 1e-12, f"{name}: relative error {err:.3g}"


@pytest.mark.parametrize("name", ["three-port", "seed post-fault (ramp stages)"])
def test_loop_without_dominance_takes_the_pivoting_solve(name, monkeypatch):
    """A plant whose loop matrix is not known to be diagonally dominant is solved with row swaps; the
    answers are those of the elimination without them and of the term-by-term form."""
    system = SYSTEMS[name]
    t, x, stage = _random_inputs(system, 1000, seed=3)
    mine = FusedPlantRHS(system)
    assert mine.dominant  # sum |kp L I| is about 0.02 for these plants
    monkeypatch.setattr(fused_module, "DOMINANCE", 0.0)
    other = FusedPlantRHS(system)
    assert not other.dominant
    ref = system.rhs_elementwise(t, x, stage)
    scale = ref.abs().amax(0)
    for got in (mine(t, x, stage), other(t, x, stage)):
        assert ((got - ref).abs() / scale).max().item() < 1e-12


@pytest.mark.parametrize("n", [1, 2, 5])
def test_elimination_solves_diagonally_dominant_systems(n):
    rng = np.random.default_rng(n)
    B = 400
    M = rng.uniform(-0.5, 0.5, size=(B, n, n)) / n  # off the diagonal each row sums to < 0.5, on it 0.8-1.2
    M[:, range(n), range(n)] = 1.0 + rng.uniform(-0.2, 0.2, size=(B, n))
    r = rng.normal(size=(B, n))
    want = np.linalg.solve(M, r[:, :, None])[:, :, 0]
    Mt, rt = torch.as_tensor(M), torch.as_tensor(r)
    got = torch.stack(fused_module.solve_rows([[Mt[:, k, j] for j in range(n)] for k in range(n)],
                                              list(rt.t().unbind(0)), pivot=False), 1)
    np.testing.assert_allclose(got.numpy(), want, rtol=1e-12, atol=1e-12 * np.abs(want).max())


def test_fused_rhs_small_and_empty_batches():
    system = SYSTEMS["seed"]
    f = FusedPlantRHS(system)
    for B in (0, 1, 3):
        t, x, stage = _random_inputs(system, B, seed=B)
        got = f(t, x, stage)
        assert got.shape == (B, 4)
        if B:
            torch.testing.assert_close(got, system.rhs_elementwise(t, x, stage), rtol=1e-12, atol=1e-9)


def test_default_engine_is_fused_and_jacobian_is_unchanged():
    system = SYSTEMS["seed"]
    system.rhs(torch.zeros(1, dtype=F64), system.to_state(torch.as_tensor(system.z0).unsqueeze(0)),
               torch.zeros(1, dtype=torch.long))
    assert system.engine == "fused" and isinstance(system.engine_rhs, FusedPlantRHS)
    J = system.jacobian()
    J_ref = PlantSystem(seed_case(), engine="elementwise").jacobian()
    np.testing.assert_allclose(J, J_ref, rtol=1e-10, atol=1e-10 * np.abs(J_ref).max())


def test_engine_switch(monkeypatch):
    system = SYSTEMS["seed"]
    monkeypatch.setenv("WPP_ROA_RHS", "elementwise")
    assert select_rhs(system) == system.rhs_elementwise
    monkeypatch.setenv("WPP_ROA_RHS", "fused")
    assert isinstance(select_rhs(system), FusedPlantRHS)
    monkeypatch.setenv("WPP_ROA_RHS", "no-such-engine")
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        assert isinstance(select_rhs(system), FusedPlantRHS)
    assert any("WPP_ROA_RHS" in str(w.message) for w in rec)


def test_engine_is_a_parameter_of_the_plant(monkeypatch):
    """PlantSystem(case, engine=...) wins over WPP_ROA_RHS, which stays the default, read once as the
    plant is built; the same labels, the same fingerprint, kept through pickling (a worker with
    another WPP_ROA_RHS runs the plant's engine); an unknown engine is refused by name."""
    import pickle

    from solvers.ode.tableaux import DOPRI5

    monkeypatch.setenv("WPP_ROA_RHS", "elementwise")
    explicit = PlantSystem(seed_case(), engine="fused")
    default = PlantSystem(seed_case())
    monkeypatch.setenv("WPP_ROA_RHS", "compiled")  # read as the plant is built, not later
    assert isinstance(explicit.engine_rhs, FusedPlantRHS)
    assert default.engine == "elementwise" and default.engine_rhs == default.rhs_elementwise
    assert explicit.fingerprint == default.fingerprint
    ell = lyapunov_ellipsoid(explicit)
    z = np.random.default_rng(11).uniform(explicit.lower, explicit.upper, size=(2000, 4))
    a, b = label_details(explicit, z, 2.25, ellipsoid=ell), label_details(default, z, 2.25, ellipsoid=ell)
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.status, b.status)
    back = pickle.loads(pickle.dumps(explicit))
    assert back.engine == "fused" and isinstance(back.engine_rhs, FusedPlantRHS)
    sent = pickle.loads(pickle.dumps(default))  # as a worker whose WPP_ROA_RHS says otherwise gets it
    assert sent.engine_rhs == sent.rhs_elementwise
    assert PlantSystem(seed_case(), engine="compiled").rk_loop(DOPRI5) is not None  # built, not yet compiled
    assert explicit.rk_loop(DOPRI5) is None
    with pytest.raises(ValueError, match=r"engine must be one of \('fused', 'elementwise', 'compiled'\) "
                                         r"\(or None: WPP_ROA_RHS, else 'fused'\), got 'gpu'"):
        PlantSystem(seed_case(), engine="gpu")


@pytest.mark.slow
def test_a_fault_scenario_passes_its_engine_to_both_plants(monkeypatch):
    from solvers import fault_scenario, seed_fault_case
    from solvers.faults.clearing import clearing_outcomes

    monkeypatch.setenv("WPP_ROA_RHS", "fused")
    sc = fault_scenario(seed_fault_case(), engine="elementwise")
    assert sc.fault_on.engine == sc.post_fault.engine == "elementwise"
    assert sc.post_fault.engine_rhs == sc.post_fault.rhs_elementwise
    default = fault_scenario(seed_fault_case())
    assert default.fault_on.engine == "fused" and isinstance(default.post_fault.engine_rhs, FusedPlantRHS)
    tc = [SEED_CCT, SEED_CCT + 1e-4]  # either side of the seed CCT: the same edge with either engine
    assert clearing_outcomes(sc, tc).stable.tolist() == clearing_outcomes(default, tc).stable.tolist() == [True, False]


def test_compiled_engine_falls_back_once_when_compilation_fails(monkeypatch):
    """A failing torch.compile: one warning, then the eager step, with the same labels."""
    import solvers.plant.compiled as compiled

    def broken(fn, **kw):
        def call(*a):
            raise RuntimeError("no C compiler")
        return call

    monkeypatch.setattr(compiled.torch, "compile", broken)
    monkeypatch.setattr(compiled, "_failed", [])
    system = PlantSystem(seed_case(), engine="compiled")
    ell = lyapunov_ellipsoid(system)
    z = np.random.default_rng(3).uniform(system.lower, system.upper, size=(300, system.dim))
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        a = label_details(system, z, 2.25, "tlroa", ellipsoid=ell)
        b = label_details(PlantSystem(seed_case(), engine="compiled"), z, 2.25, "tlroa", ellipsoid=ell)  # not again
    assert sum("Runge-Kutta step failed" in str(w.message) for w in rec) == 1
    ref = label_details(PlantSystem(seed_case(), engine="fused"), z, 2.25, "tlroa", ellipsoid=ell)
    for got in (a, b):
        np.testing.assert_array_equal(got.labels, ref.labels)
        np.testing.assert_array_equal(got.time_to_region, ref.time_to_region)


@pytest.mark.parametrize("name,n_points", [("seed", 20_000), ("seed post-fault (ramp stages)", 2_000)])
def test_labels_identical_with_either_engine(name, n_points):
    system, reference = _systems("fused")[name], _systems("elementwise")[name]
    assert isinstance(system.engine_rhs, FusedPlantRHS) and reference.engine_rhs == reference.rhs_elementwise
    ell = lyapunov_ellipsoid(system)
    z = np.random.default_rng(7).uniform(system.lower, system.upper, size=(n_points, system.dim))
    ref = label_details(reference, z, system.case.horizon, "tlroa", ellipsoid=ell)
    got = label_details(system, z, system.case.horizon, "tlroa", ellipsoid=ell)
    assert (got.labels == ref.labels).all(), f"{int((got.labels != ref.labels).sum())} labels differ"
    np.testing.assert_array_equal(got.status, ref.status)
    fin = np.isfinite(ref.time_to_region)
    np.testing.assert_allclose(got.time_to_region[fin], ref.time_to_region[fin], rtol=1e-8, atol=1e-9)
