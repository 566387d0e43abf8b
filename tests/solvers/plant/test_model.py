"""The seed plant (docs/model.md): equilibrium, Jacobian, coordinates, and the batched engine against the
independent scipy reference (solvers.plant.reference), steady and post-fault (staged), in both directions."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from solvers import Event, Status, integrate
from solvers.plant.model import EquilibriumError, PlantSystem, Stage
from solvers.plant.reference import ReferencePlant, reference_trajectory

F64 = torch.float64
TOL = dict(rtol=1e-10, atol=1e-12)
PF_TOL = dict(rtol=1e-9, atol=1e-11)  # the staged system is ~2x dearer per step; still far inside 1e-6
WMAX = 2 * math.pi * 5


def _assert_rel(got, ref, rel=1e-6):
    got, ref = np.asarray(got), np.asarray(ref)
    err = np.max(np.abs(got - ref) / np.maximum(np.abs(ref), 1.0))
    assert err < rel, f"relative error {err:.3g} exceeds {rel:g}"


# ----------------------------------------------------------------------------- equilibrium
def test_equilibrium_is_synchronous(seed_system, seed_case):
    s = seed_system
    z0 = s.z0
    assert z0.shape == (4,) and z0[1] == 0.0 and z0[3] == 0.0
    # vq = 0 at the equilibrium, in the engine and in the independent reference (w = 0: vq = a(theta))
    assert float(s.vq(z0).abs().max()) < 1e-6
    ref = ReferencePlant(seed_case)
    assert np.abs(ref.vq(z0[0::2], np.zeros(2), 0.0, 0)).max() < 1e-6
    # it is a rest point of the flow, and zeta = u - kp vq = 0 there
    assert float(s.vector_field(torch.as_tensor(z0).unsqueeze(0)).abs().max()) < 1e-9
    np.testing.assert_allclose(ref.from_z(z0, 0.0, 0), [z0[0], z0[2], 0.0, 0.0], atol=1e-9)
    # angles are where the paper's eq. 13 guess puts them (sin th ~ w0 L id / |E| for the WT), within a few degrees
    guess = math.asin(seed_case.w0 * seed_case.network.L[0, 0] * seed_case.converters[0].id / abs(seed_case.network.E[0]))
    assert abs(z0[0] - guess) < 0.2 and 0.1 < z0[2] < z0[0] < 1.0


def test_jacobian_hurwitz_with_pll_bandwidth(seed_system):
    A = seed_system.jacobian()
    assert A.shape == (4, 4)
    ev = np.linalg.eigvals(A)
    assert ev.real.max() < 0
    complex_ev = ev[np.abs(ev.imag) > 1e-9]
    assert len(complex_ev) == 4  # two oscillatory pairs
    f_hz = np.abs(complex_ev.imag) / (2 * math.pi)
    assert np.all((4.0 <= f_hz) & (f_hz <= 5.0)), f_hz
    np.testing.assert_allclose(np.sort_complex(seed_system.eigenvalues), np.sort_complex(ev), rtol=1e-12)
    # structure: d theta/dt = w exactly
    np.testing.assert_allclose(A[0], [0, 1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(A[2], [0, 0, 0, 1], atol=1e-12)


def test_jacobian_matches_finite_differences(seed_system):
    s = seed_system
    points = [s.z0, s.z0 + np.array([0.4, 5.0, -0.3, -12.0])]
    for z in points:
        A = s.jacobian(z)
        h = np.array([1e-6, 1e-5, 1e-6, 1e-5])
        E = np.eye(4) * h
        zz = torch.as_tensor(np.concatenate([z + E, z - E]), dtype=F64)
        f = s.vector_field(zz).numpy()
        fd = ((f[:4] - f[4:]) / (2 * h[:, None])).T
        scale = np.abs(A).max(axis=1, keepdims=True)
        np.testing.assert_allclose(A / scale, fd / scale, rtol=0, atol=1e-6)


def test_vq_matches_reference(seed_system, seed_case, post_fault):
    rng = np.random.default_rng(1)
    s = seed_system
    z = s.lower + (s.upper - s.lower) * rng.random((8, 4))
    ref = ReferencePlant(seed_case)
    got = s.vq(z).numpy()
    want = np.array([ref.vq(p[0::2], p[1::2], 0.0, 0) for p in z])
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-9 * np.abs(want).max())
    # during the current ramp (stage 0 at t = 0.2: id = 0.2 * rate, dI/dt = rate)
    refpf = ReferencePlant(seed_case, post_fault.stages)
    got = post_fault.vq(z, t=0.2, stage=0).numpy()
    want = np.array([refpf.vq(p[0::2], p[1::2], 0.2, 0) for p in z])
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-9 * np.abs(want).max())
    # per-row times and stages: each row as its own call gives it
    ts, ks = np.linspace(0.0, 0.9, len(z)), np.arange(len(z)) % 2
    rows = post_fault.vq(z, t=ts, stage=ks).numpy()
    one = np.concatenate([post_fault.vq(z[i:i + 1], t=ts[i], stage=int(ks[i])).numpy() for i in range(len(z))])
    np.testing.assert_allclose(rows, one, rtol=1e-13, atol=1e-12)


def test_coordinates_round_trip(seed_system):
    s = seed_system
    rng = np.random.default_rng(2)
    z = torch.as_tensor(s.lower + (s.upper - s.lower) * rng.random((5, 4)), dtype=F64)
    x = s.to_state(z)
    assert x.shape == (5, 4) and s.state_dim == 4
    torch.testing.assert_close(x[:, :2], z[:, 0::2], rtol=0, atol=0)
    torch.testing.assert_close(x[:, 2:], WMAX * torch.atanh(z[:, 1::2] / WMAX), rtol=1e-15, atol=0)
    torch.testing.assert_close(s.to_z(x), z, rtol=1e-13, atol=1e-13)


def test_coordinates_tangent_is_the_derivative_of_to_z(seed_system):
    """The closed-form derivative of to_z (vector_field's chain rule) against forward-mode differentiation of
    to_z, at states deep in saturation too."""
    from solvers.ode.system import ODESystem

    s = seed_system
    rng = np.random.default_rng(3)
    x = torch.as_tensor(rng.normal(0.0, 1.0, (50, 4)) * [1.0, 1.0, 40.0, 40.0])
    x[:5, 2:] *= 10.0
    dx = torch.as_tensor(rng.normal(size=(50, 4)))
    t, st = torch.zeros(50, dtype=F64), torch.zeros(50, dtype=torch.long)
    torch.testing.assert_close(s.to_z_tangent(x, dx, t, st), ODESystem.to_z_tangent(s, x, dx, t, st),
                               rtol=1e-14, atol=1e-15)


def test_domain_matches_model_md(seed_system):
    s = seed_system
    th = s.z0[0::2]
    np.testing.assert_allclose(s.lower, [th[0] - 2 * math.pi, -0.95 * WMAX, th[1] - 2 * math.pi, -0.95 * WMAX], rtol=1e-15)
    np.testing.assert_allclose(s.upper, [th[0] + 2 * math.pi, 0.95 * WMAX, th[1] + 2 * math.pi, 0.95 * WMAX], rtol=1e-15)
    assert s.names == ("x1", "x2", "y1", "y2") and s.units == ("rad", "rad/s", "rad", "rad/s")
    assert s.dim == 4 and s.n_stages == 1 and s.switch_times == ()


def test_check_z_rejects_w_at_or_above_wmax(seed_system):
    s = seed_system
    z0 = s.z0
    with pytest.raises(ValueError, match=r"z\[0\]: \|y2\| = 31.4159 rad/s is not below wmax"):
        s.check_z([[z0[0], 0.0, z0[2], WMAX]])
    with pytest.raises(ValueError, match=r"z0\[1\]: \|x2\| = 40 rad/s"):
        integrate(s, [list(z0), [z0[0], -40.0, z0[2], 0.0]], 0.0, 1.0, **TOL)
    with pytest.raises(ValueError, match=r"z\[0, 1\] is nan"):
        s.check_z([[0.0, float("nan"), 0.0, 0.0]])
    with pytest.raises(ValueError, match=r"shape \(batch, 4\)"):
        s.check_z([[0.0, 0.0, 0.0]])
    ok = s.check_z([[z0[0], 0.999 * WMAX, z0[2], -0.999 * WMAX]])
    assert ok.shape == (1, 4)


def test_too_much_current_raises_equilibrium_error(seed_case):
    wt, st = seed_case.converters
    big = seed_case.with_(converters=(dataclasses.replace(wt, id=5 * wt.id, imax=5 * wt.imax), st), fault=None)
    with pytest.raises(EquilibriumError, match="too much current for the grid strength"):
        PlantSystem(big)
    assert issubclass(EquilibriumError, ValueError)


def test_no_grid_voltage_raises_equilibrium_error(seed_case):
    dead = dataclasses.replace(seed_case.network, E=np.zeros(2, complex))
    with pytest.raises(EquilibriumError, match=r"port 1 has no open-circuit voltage \(E = 0\)"):
        PlantSystem(seed_case.with_(network=dead, fault=None))


def test_stronger_loading_moves_the_angle(seed_case, seed_system):
    wt, st = seed_case.converters
    heavier = PlantSystem(seed_case.with_(converters=(dataclasses.replace(wt, id=1.5 * wt.id, imax=1.5 * wt.imax), st),
                                          fault=None))
    assert heavier.z0[0] > seed_system.z0[0] + 0.1
    assert float(heavier.vq(heavier.z0).abs().max()) < 1e-6


# ----------------------------------------------------------------------------- trajectories
def test_engine_matches_reference_on_random_points(seed_system, seed_case):
    s = seed_system
    rng = np.random.default_rng(0)
    z0 = s.lower + (s.upper - s.lower) * rng.random((6, 4))
    sol = integrate(s, z0, 0.0, 1.0, **TOL)
    assert (sol.status == Status.FINISHED).all()
    ref = ReferencePlant(seed_case)
    want = np.array([reference_trajectory(ref, p, 0.0, 1.0) for p in z0])
    _assert_rel(sol.z.numpy(), want, 1e-6)


# ----------------------------------------------------------------------------- the post-fault (staged) system
@pytest.fixture(scope="module")
def pf_points(post_fault):
    return torch.as_tensor(post_fault.z0 + np.array([[0.3, 5.0, -0.2, -3.0], [-0.5, -10.0, 0.4, 8.0]]), dtype=F64)


@pytest.fixture(scope="module")
def pf_forward(post_fault, pf_points):
    times = []

    def spy(t, z, st):
        times.extend(zip(t.tolist(), st.tolist()))
        return torch.zeros_like(t, dtype=torch.bool)

    sol = integrate(post_fault, pf_points, 0.0, 1.0, events=[Event("spy", spy)], **PF_TOL)
    return sol, times


def test_post_fault_stages(post_fault, seed_case):
    pf = post_fault
    assert pf.n_stages == 2 and pf.switch_times == (0.5,)
    s0, s1 = pf.stages
    ipk = seed_case.converters[1].iq
    # the WT id ramps 0 -> 20 pu at 40 pu/s (2 pu/s per turbine): 0.5 s
    np.testing.assert_allclose(s0.id, [0.0, 0.0])
    np.testing.assert_allclose(s0.did, [40 * ipk, 0.0], rtol=1e-14)
    np.testing.assert_allclose(s0.iq, [0.0, ipk], rtol=1e-14)
    assert s0.duration == pytest.approx(0.5, rel=1e-14) and math.isinf(s1.duration)
    np.testing.assert_allclose(s1.id, [20 * ipk, 0.0], rtol=1e-14)
    np.testing.assert_allclose(s1.did, [0.0, 0.0])
    np.testing.assert_allclose(pf.z0, PlantSystem(seed_case).z0, rtol=0, atol=1e-12)


def test_post_fault_forward_lands_on_switch_and_matches_reference(post_fault, seed_case, pf_points, pf_forward):
    sol, times = pf_forward
    assert (sol.status == Status.FINISHED).all() and sol.stage.tolist() == [1, 1]
    # the switch is an accepted point of every sample, entered in stage 1
    assert times.count((0.5, 1)) >= 2  # a rejected step re-checks the same point
    assert all(st == (0 if t < 0.5 else 1) for t, st in times)
    ref = ReferencePlant(seed_case, post_fault.stages)
    want = np.array([reference_trajectory(ref, p, 0.0, 1.0) for p in pf_points.numpy()])
    _assert_rel(sol.z.numpy(), want, 1e-6)


def test_post_fault_backward_matches_reference(post_fault, seed_case):
    z1 = post_fault.z0 + np.array([[2e-3, 0.05, -1e-3, -0.03], [-1e-3, 0.02, 3e-3, 0.04]])
    sol = integrate(post_fault, z1, 1.0, 0.0, **PF_TOL)
    assert (sol.status == Status.FINISHED).all() and sol.stage.tolist() == [0, 0]
    assert torch.equal(sol.t, torch.zeros(2, dtype=F64))
    ref = ReferencePlant(seed_case, post_fault.stages)
    want = np.array([reference_trajectory(ref, p, 1.0, 0.0) for p in z1])
    _assert_rel(sol.z.numpy(), want, 1e-6)


@pytest.fixture(scope="module")
def pf_first_half(post_fault, pf_points):
    return integrate(post_fault, pf_points, 0.0, 0.5, **PF_TOL)


def test_post_fault_chained_through_the_switch(post_fault, pf_forward, pf_first_half):
    """0 -> 0.5, then 0.5 -> 1 started in the stage the first leg reported (stage 0 is kept for one more
    ulp through a switch_times override when the first leg stopped before the jump), equals 0 -> 1."""
    whole, _ = pf_forward
    first = pf_first_half
    assert torch.equal(first.t, torch.full((2,), 0.5, dtype=F64))
    stages = first.stage.tolist()
    assert stages in ([0, 0], [1, 1])
    st = [np.nextafter(0.5, 1.0)] if stages[0] == 0 else None
    second = integrate(post_fault, first.z, 0.5, 1.0, switch_times=st, **PF_TOL)
    torch.testing.assert_close(second.z, whole.z, rtol=1e-9, atol=1e-9)


def test_post_fault_chained_plain(post_fault, pf_forward, pf_first_half):
    whole, _ = pf_forward
    first = pf_first_half
    second = integrate(post_fault, first.z, 0.5, 1.0, **PF_TOL)
    torch.testing.assert_close(second.z, whole.z, rtol=1e-9, atol=1e-9)


def test_post_fault_per_sample_switch_times(post_fault, pf_points, pf_forward, seed_case):
    """A per-sample switch at 0.3 s equals a system whose ramp stage lasts 0.3 s (the ramp is cut short)."""
    whole, _ = pf_forward
    sol = integrate(post_fault, pf_points, 0.0, 1.0, switch_times=[[0.5], [0.3]], **PF_TOL)
    torch.testing.assert_close(sol.z[0], whole.z[0], rtol=1e-12, atol=1e-12)
    s0, s1 = post_fault.stages
    short = PlantSystem(seed_case, [dataclasses.replace(s0, duration=0.3), s1])
    alone = integrate(short, pf_points[1:], 0.0, 1.0, **PF_TOL)
    torch.testing.assert_close(sol.z[1], alone.z[0], rtol=1e-9, atol=1e-9)
    assert float((sol.z[1] - whole.z[1]).abs().max()) > 1e-4  # the override did change something
    for bad in ([0.5, 0.6], [[0.5, 0.6], [0.5, 0.6]], [[0.5], [0.5], [0.5]]):
        with pytest.raises(ValueError, match=r"switch_times must have shape \(2, 1\) or \(1,\)"):
            integrate(post_fault, pf_points, 0.0, 1.0, switch_times=bad, **PF_TOL)


def test_stage_validation(seed_case):
    net = seed_case.network
    z2 = np.zeros(2)
    good_last = Stage(net, np.array([1.0, 0.0]), np.zeros(2), z2, z2)
    with pytest.raises(ValueError, match="last stage must have infinite duration"):
        PlantSystem(seed_case, [dataclasses.replace(good_last, duration=1.0)])
    with pytest.raises(ValueError, match="last stage must have constant currents"):
        PlantSystem(seed_case, [dataclasses.replace(good_last, did=np.array([1.0, 0.0]))])
    with pytest.raises(ValueError, match="stage 0: duration must be positive and finite"):
        PlantSystem(seed_case, [dataclasses.replace(good_last, duration=0.0), good_last])
    with pytest.raises(ValueError, match="stage 0: id must have 2 entries"):
        PlantSystem(seed_case, [dataclasses.replace(good_last, id=np.zeros(3))])
    with pytest.raises(ValueError, match="stages must not be empty"):
        PlantSystem(seed_case, [])
