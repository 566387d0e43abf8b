"""Fault scenarios: partial faults as case data, the fault-on plant, the switch, staged reverse time."""

import numpy as np
import pytest
import torch

import solvers
from solvers.cases import CaseError, I_PK, N_WT, V_PK, load_case, save_case, seed_case
from solvers.faults import fault_on_system, fault_scenario, post_fault_system, seed_fault_case, with_partial_fault
from solvers.integrate import integrate
from solvers.plant import Stage
from solvers.reference import ReferencePlant, reference_trajectory


def test_partial_fault_currents_and_toml_round_trip(tmp_path):
    c = seed_fault_case(retained_voltage=0.6, frt_gain=2.0)
    f = c.fault
    wt, st = c.converters
    assert (wt.kind, st.kind) == ("wt", "statcom")
    assert f.iq[0] == pytest.approx(0.8 * N_WT * I_PK) and f.id[0] == pytest.approx(0.6 * N_WT * I_PK)
    assert f.iq[1] == pytest.approx(I_PK) and f.id[1] == 0.0
    np.testing.assert_allclose(f.network.E, 0.6 * V_PK)
    assert f.network.R[0, 1] == 0.0 and f.network.L[0, 1] == 0.0
    # the impedances are the seed fault's
    np.testing.assert_allclose(f.network.L, seed_case().fault.network.L)
    path = tmp_path / "partial.toml"
    save_case(c, path)
    text = path.read_text()
    assert "retained_voltage = 0.6" in text and "frt_gain = 2.0" in text and "\nid =" not in text.split("[fault]")[1]
    back = load_case(path)
    for key in ("id", "iq", "iq_post", "ramp_rate"):
        np.testing.assert_array_equal(getattr(back.fault, key), getattr(f, key))
    np.testing.assert_array_equal(back.fault.network.E, f.network.E)
    assert (back.fault.retained_voltage, back.fault.frt_gain) == (0.6, 2.0)
    # the gain caps at 1 pu: bolted fault with K >= 1 is the seed fault
    b = seed_fault_case(retained_voltage=0.0, frt_gain=3.0).fault
    s = seed_case().fault
    np.testing.assert_allclose(b.iq, s.iq)
    np.testing.assert_allclose(b.id, s.id, atol=1e-9)
    np.testing.assert_allclose(b.network.R, s.network.R)


def test_explicit_currents_override_partial_fault():
    d = seed_case().to_dict()
    d["fault"] = {"retained_voltage": 0.5, "frt_gain": 1.0, "id": [1000.0, 0.0], "iq": [2000.0, 0.0],
                  "ramp_rate": [1e5, 0.0]}
    c = solvers.PlantCase.from_dict(d)
    assert c.fault.id[0] == 1000.0 and c.fault.iq[1] == 0.0 and c.fault.network.E[0] == pytest.approx(0.5 * V_PK)
    assert c.fault.to_dict()["id"] == [1000.0, 0.0] and "network" not in c.fault.to_dict()


@pytest.mark.parametrize("field, value, message", [
    ("retained_voltage", 1.0, r"fault.retained_voltage must lie in \[0, 1\)"),
    ("retained_voltage", -0.1, r"fault.retained_voltage must lie in \[0, 1\)"),
    ("frt_gain", -1.0, "fault.frt_gain must not be negative"),
    ("frt_gain", "x", "fault.frt_gain must be a number"),
])
def test_partial_fault_bad_input(field, value, message):
    d = seed_case().to_dict()
    d["fault"] = {"retained_voltage": 0.2, field: value, "ramp_rate": [1e5, 0.0]}
    with pytest.raises(CaseError, match=message) as exc:
        solvers.PlantCase.from_dict(d)
    assert "\n" not in str(exc.value)
    with pytest.raises(CaseError, match=message):
        with_partial_fault(seed_case(), **{"retained_voltage": 0.2, field: value})


def test_bad_converter_kind():
    d = seed_case().to_dict()
    d["converter"][0]["kind"] = "battery"
    with pytest.raises(CaseError, match=r"converter 'WT'.kind must be one of"):
        solvers.PlantCase.from_dict(d)


def test_no_fault_is_a_named_error():
    c = seed_case().with_(fault=None)
    for fn in (fault_on_system, post_fault_system, fault_scenario):
        with pytest.raises(CaseError, match="fault: case 'seed' has no \\[fault\\] table"):
            fn(c)


def test_fault_on_system_starts_at_the_pre_fault_equilibrium():
    fo = fault_on_system(seed_case())
    np.testing.assert_allclose(fo.z0, solvers.seed_system().z0)
    assert fo.eigenvalues is None and fo.n_stages == 1
    assert float(fo.stages[0].network.E[0].real) == 0.0
    assert solvers.post_fault_system is post_fault_system


def _zeta(system, z, t=0.0, stage=None):
    x = system.to_state(torch.as_tensor(z))
    kp = torch.tensor(system.kp, dtype=torch.float64)
    return x[:, system.n:] - kp * system.vq(z, t=t, stage=stage)


def test_theta_and_zeta_continuous_at_clearing_and_ramp_end():
    sc = fault_scenario(seed_case())
    z = torch.tensor(np.array([[1.0, 5.0, 0.5, 3.0], [0.7, -2.0, 0.4, 1.0]]))
    zp = sc.to_post_fault(z, torch.tensor([0.3, 0.3]))
    np.testing.assert_array_equal(zp[:, 0::2], z[:, 0::2])
    assert (zp[:, 1::2] - z[:, 1::2]).abs().max() > 0.1          # w jumps with vq
    np.testing.assert_allclose(_zeta(sc.post_fault, zp, 0.0, 0), _zeta(sc.fault_on, z), rtol=0, atol=1e-9)
    # the second switch (end of the id ramp) inside the post-fault plant
    post = sc.post_fault
    t_end = post.switch_times[0]
    sol = integrate(post, zp, 0.0, t_end, rtol=1e-8, atol=1e-8)
    assert (sol.stage == 1).all()
    x = post.to_state(sol.z, sol.t, sol.stage)
    kp = torch.tensor(post.kp, dtype=torch.float64)
    z_after = sol.z
    zeta_after = x[:, 2:] - kp * post.vq(z_after, t=t_end, stage=1)
    sol0 = integrate(post, zp, 0.0, t_end - 1e-12, rtol=1e-8, atol=1e-8)
    zeta_before = post.to_state(sol0.z, sol0.t, sol0.stage)[:, 2:] - kp * post.vq(sol0.z, t=t_end - 1e-12, stage=0)
    np.testing.assert_allclose(zeta_after, zeta_before, atol=1e-5)


def test_fault_then_post_fault_matches_the_scipy_reference():
    """Fault-on run, switch, post-fault run vs solve_ivp of the plain model with theta, zeta carried."""
    case = seed_case()
    sc = fault_scenario(case)
    from solvers.clearing import fault_on_trajectory

    tcs = np.array([0.6])
    z_fo, _ = fault_on_trajectory(sc, tcs, rtol=1e-10, atol=1e-10)
    zp = sc.to_post_fault(z_fo, torch.as_tensor(tcs))
    tau = 0.6   # across the end of the ramp at 0.5 s
    ours = integrate(sc.post_fault, zp, 0.0, tau, rtol=1e-10, atol=1e-10).z.numpy()
    f = case.fault
    for k, tc in enumerate(tcs):
        stages = [Stage(f.network, f.id, f.iq, np.zeros(2), np.zeros(2), float(tc)), *sc.post_fault.stages]
        ref = reference_trajectory(ReferencePlant(case, stages), sc.start, 0.0, tc + tau, rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(ours[k], ref, rtol=0, atol=2e-5)


def test_post_fault_domain_holds_the_fault_on_states():
    sc = fault_scenario(seed_case())
    from solvers.clearing import fault_on_trajectory

    tcs = np.arange(0.0, 1.2001, 0.01)
    zp = sc.to_post_fault(fault_on_trajectory(sc, tcs)[0], torch.as_tensor(tcs))
    assert bool(sc.post_fault.in_domain(zp).all())


def test_reverse_time_tlroa_of_the_staged_post_fault_plant():
    """Samples of backward runs of the time-varying post-fault plant lie in its region at t = 0."""
    sc = fault_scenario(seed_case())
    post = sc.post_fault
    res = solvers.reverse_time_tlroa(post, horizon=1.0, n_initial=3, ellipsoid=sc.ellipsoid, n_samples=3,
                                     rtol=1e-9, atol=1e-9)
    assert np.all(res.interior_time >= post.switch_times[-1])
    assert len(res.interior) >= 4 and len(res.boundary) == 3
    pts = np.vstack([res.interior, res.boundary])
    # boundary points need a little more than T (they are on the boundary); interior ones less
    y2 = solvers.label(post, pts, horizon=1.05, kind="tlroa", ellipsoid=sc.ellipsoid, rtol=1e-9, atol=1e-9)
    assert y2.all()
