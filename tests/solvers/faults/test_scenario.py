"""Fault scenarios: partial faults as case data, the fault-on plant, the switch, staged reverse time."""

import numpy as np
import pytest
import torch

import solvers
from solvers.case_files import load_case
from solvers.plant.case import CaseError, I_PK, N_WT, V_PK, save_case, seed_case
from solvers.faults.scenario import fault_on_system, fault_scenario, post_fault_system, seed_fault_case, with_partial_fault
from solvers.ode.integrator import integrate
from solvers.plant.model import Stage
from solvers.plant.reference import ReferencePlant, reference_run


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


@pytest.mark.parametrize("extra", [
    {"id": [1000.0, 0.0], "iq": [2000.0, 0.0]},
    {"id": [1000.0, 0.0]},
    {"iq": [2000.0, 0.0]},
    {"network": {"R": [[1e-4, 0.0], [0.0, 1e-4]], "L": [[1e-6, 0.0], [0.0, 1e-6]], "E_d": [0.0, 0.0]}},
])
@pytest.mark.parametrize("partial", [{"retained_voltage": 0.5}, {"frt_gain": 1.0},
                                     {"retained_voltage": 0.5, "frt_gain": 1.0}])
def test_partial_fault_and_explicit_fields_contradict(partial, extra):
    """retained_voltage / frt_gain derive the network and currents: explicit ones beside them are an error."""
    d = seed_case().to_dict()
    d["fault"] = {**partial, **extra, "ramp_rate": [1e5, 0.0]}
    with pytest.raises(CaseError) as exc:
        solvers.PlantCase.from_dict(d)
    msg = str(exc.value)
    assert "\n" not in msg and "cannot be given with them" in msg
    for key in (*partial, *extra):
        assert f"fault.{key}" in msg


def test_partial_fault_with_an_explicit_network_says_so():
    """Not "fault.network must be given" (it is given): the message names the contradiction."""
    d = seed_case().to_dict()
    d["fault"] = {"retained_voltage": 0.2, "network": d["network"], "id": [0.0, 0.0], "iq": [0.0, 0.0]}
    with pytest.raises(CaseError, match="describe the fault either way, not both") as exc:
        solvers.PlantCase.from_dict(d)
    assert "must be given" not in str(exc.value)


def test_network_description_fault_contradictions(tmp_path):
    """short_bus is a bolted fault: no retained_voltage beside it; and no fault at the ideal source bus."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[3] / "cases" / "seed_network.toml").read_text()
    bad = tmp_path / "partial.toml"
    bad.write_text(text.replace('short_bus = "POC"', 'short_bus = "POC"\nretained_voltage = 0.3'))
    with pytest.raises(CaseError, match=r"fault.short_bus is a bolted fault at that bus, so fault.retained_voltage"):
        load_case(bad)
    grid = tmp_path / "grid.toml"
    grid.write_text(text.replace('short_bus = "POC"', 'short_bus = "GRID"'))
    with pytest.raises(CaseError, match="'GRID' is the grid's ideal source bus.*changes nothing"):
        load_case(grid)
    assert load_case(Path(__file__).resolve().parents[3] / "cases" / "seed_network.toml").fault.retained_voltage is None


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


def test_fault_on_system_starts_where_zeta_is_continuous():
    """At inception theta and zeta keep their pre-fault values (0 for zeta) and w jumps (docs/model.md)."""
    case = seed_case()
    fo = fault_on_system(case)
    pre = solvers.seed_system()
    np.testing.assert_allclose(fo.pre_fault_z0, pre.z0)
    np.testing.assert_array_equal(fo.z0[0::2], pre.z0[0::2])
    # zeta of the pre-fault equilibrium is 0 in the pre-fault plant, and stays 0 in the fault-on one
    np.testing.assert_allclose(pre.zeta(pre.z0).numpy(), 0.0, atol=1e-12)
    np.testing.assert_allclose(_zeta(fo, fo.z0[None]).numpy(), 0.0, atol=1e-12)
    # w(0+) = sat(kp vq_fault(0+) + 0), by the reference model's own Newton on (theta, zeta = 0)
    ref = ReferencePlant(case, fo.stages)
    u = ref.solve_u(pre.z0[0::2], np.zeros(2), 0.0, 0)
    np.testing.assert_allclose(fo.z0[1::2], ref.wmax * np.tanh(u / ref.wmax), rtol=1e-12, atol=0)
    np.testing.assert_allclose(fo.z0[1::2], [0.14555, 0.08875], atol=5e-6)
    assert fault_scenario(case).start.tolist() == fo.z0.tolist()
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


def _reference_stages(case, tc):
    """The seed fault's stages written from the case data alone: fault-on for tc, id ramp, steady."""
    f, n = case.fault, case.n
    target = np.array([c.id for c in case.converters])
    gap = target - f.id
    ramp = np.where(f.ramp_rate > 0, np.abs(gap) / np.where(f.ramp_rate > 0, f.ramp_rate, 1.0), 0.0)
    rate = np.where(ramp > 0, np.sign(gap) * f.ramp_rate, 0.0)
    zeros = np.zeros(n)
    return [Stage(f.network, f.id, f.iq, zeros, zeros, float(tc)),
            Stage(case.network, f.id, f.iq_post, rate, zeros, float(ramp.max())),
            Stage(case.network, target, f.iq_post, zeros, zeros)]


def _reference_fault(case, tc, t_end):
    """Reference state y = (theta, zeta) at ``t_end`` after inception: starts at (theta0, zeta = 0), carried across."""
    th0 = solvers.seed_system().z0[0::2] if case.name == "seed" else solvers.PlantSystem(case).z0[0::2]
    ref = ReferencePlant(case, _reference_stages(case, tc))
    y, k = reference_run(ref, np.concatenate([th0, np.zeros(case.n)]), 0.0, t_end, rtol=1e-11, atol=1e-11)
    return ref, y, k, th0


def test_fault_on_trajectory_matches_the_reference_from_the_pre_fault_state():
    """The fault-on run vs solve_ivp of the plain model in (theta, zeta), started at (theta0, 0)."""
    case = seed_case()
    sc = fault_scenario(case)
    from solvers.faults.clearing import fault_on_trajectory

    ts = np.array([0.1, 0.3, 0.74])
    ours, _ = fault_on_trajectory(sc, ts, rtol=1e-11, atol=1e-11)
    for k, t in enumerate(ts):
        ref, y, stage, _ = _reference_fault(case, 5.0, float(t))
        np.testing.assert_allclose(ours[k].numpy(), ref.to_z(y, float(t), stage), rtol=0, atol=1e-7)
    # the figure: w_WT(0.1 s) by the model's equations is 1.018 rad/s (0.873 with w continuous)
    assert abs(float(ours[0, 1]) - 1.018) < 1e-3


def test_fault_then_post_fault_matches_the_scipy_reference():
    """Fault-on run, switch, post-fault run vs solve_ivp of the plain model with theta, zeta carried."""
    case = seed_case()
    sc = fault_scenario(case)
    from solvers.faults.clearing import fault_on_trajectory

    tc, tau = 0.6, 0.6   # across the end of the ramp at 0.5 s
    z_fo, _ = fault_on_trajectory(sc, np.array([tc]), rtol=1e-10, atol=1e-10)
    zp = sc.to_post_fault(z_fo, torch.tensor([tc]))
    ours = integrate(sc.post_fault, zp, 0.0, tau, rtol=1e-10, atol=1e-10).z.numpy()[0]
    ref, y, stage, _ = _reference_fault(case, tc, tc + tau)
    np.testing.assert_allclose(ours, ref.to_z(y, tc + tau, stage), rtol=0, atol=2e-5)


@pytest.mark.slow
def test_seed_cct_agrees_with_the_reference_model():
    """The CCT by bisection on the reference model (solve_ivp in (theta, zeta), no plant code) and by the project.

    Reference: a clearing time is stable when 3 s after clearing the angles are back at theta0
    (within 1e-3 rad); an unstable one has slipped poles by then.  Its edge, bisected to 0.05 ms,
    lies at 738.2 ms; the project's ground truth puts the same clearing times on the same sides.
    """
    from solvers.faults.clearing import clearing_outcomes

    case = seed_case()

    def ref_stable(tc):
        _, y, _, th0 = _reference_fault(case, tc, tc + 3.0)
        d = np.abs(y[:2] - th0).max()
        assert d < 1e-3 or d > 1.0          # settled or slipped: nothing in between at 3 s
        return d < 1e-3

    lo, hi = 0.730, 0.750
    assert ref_stable(lo) and not ref_stable(hi)
    while hi - lo > 5e-5:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ref_stable(mid) else (lo, mid)
    assert 0.7381 < lo < 0.7384
    out = clearing_outcomes(fault_scenario(case), [lo - 1e-4, hi + 1e-4])
    assert out.stable.tolist() == [True, False]


def test_post_fault_domain_holds_the_fault_on_states():
    sc = fault_scenario(seed_case())
    from solvers.faults.clearing import fault_on_trajectory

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


def _with_ramp_rate(rate):
    case = seed_case()
    f = case.fault
    fault = type(f)(f.network, f.id, f.iq, f.iq_post, np.array([float(rate), 0.0]), f.retained_voltage, f.frt_gain,
                    f.derived)
    return case.with_(fault=fault)


def test_a_very_fast_ramp_is_its_limit_not_a_numerical_failure():
    """Above 7.9e9 A/s the ramp is a step of id with the zeta jump it leaves; just below it is integrated.

    The two agree after the ramp (angles within 1.2 mrad, frequencies within 0.03 rad/s), where the
    ideal step (zeta continuous) is 0.57 rad/s away: the limit keeps the PI integrator's impulse.
    """
    from solvers.faults.clearing import clearing_outcomes, fault_on_trajectory
    from solvers.faults.scenario import FAST_RAMP_SATURATION, ramp_plan

    c = seed_case().converters
    limit = FAST_RAMP_SATURATION * c[1].wmax / (c[1].kp * abs(seed_case().network.L[1, 0]))
    below, fast, step = (fault_scenario(_with_ramp_rate(r)) for r in (0.999 * limit, 1e14, 0.0))
    assert ramp_plan(_with_ramp_rate(0.999 * limit)).impulse.tolist() == [0.0, 0.0]
    assert ramp_plan(_with_ramp_rate(1e14)).impulse[0] == pytest.approx(N_WT * I_PK)
    assert fast.post_fault.n_stages == 1 and below.post_fault.n_stages == 2
    tcs = np.array([0.1, 0.3, 0.5, 0.7, 0.74])
    z, _ = fault_on_trajectory(below, tcs)
    tt = torch.as_tensor(tcs)
    after = integrate(below.post_fault, below.to_post_fault(z, tt), 0.0, below.post_fault.switch_times[0],
                      rtol=1e-10, atol=1e-10).z
    lim = fast.to_post_fault(z, tt)
    assert float((after[:, 0::2] - lim[:, 0::2]).abs().max()) < 1.2e-3
    assert float((after[:, 1::2] - lim[:, 1::2]).abs().max()) < 0.03
    assert float((after[:, 1::2] - step.to_post_fault(z, tt)[:, 1::2]).abs().max()) > 0.3
    out = clearing_outcomes(fast, [0.3, 0.8])
    assert out.stable.tolist() == [True, False] and 3 not in out.status.tolist()


def test_a_ramp_longer_than_the_horizon_is_refused_naming_both_times():
    """2 A/s (a pu/s-for-A/s slip) ends 1.4e5 s after clearing: every clearing would be 'unstable'."""
    from solvers.faults.clearing import clearing_outcomes

    sc = fault_scenario(_with_ramp_rate(2.0))
    with pytest.raises(ValueError, match=r"constant only 141999 s after t = 0.*roa horizon of 10 s") as exc:
        clearing_outcomes(sc, [0.3])
    assert "\n" not in str(exc.value)
    with pytest.raises(ValueError, match="tlroa horizon of 2.25 s"):
        solvers.label(sc.post_fault, sc.post_fault.z0, horizon=2.25, ellipsoid=sc.ellipsoid)


def test_a_plant_is_built_again_from_its_recipe():
    """Each of the case's systems records which system of which case it is, and its recipe builds
    the same plant again (the same fingerprint), from the recorded case or from a given one."""
    from solvers import PlantSystem, system_from_recipe
    from solvers.faults.scenario import POST_FAULT_THETA_HALFWIDTH

    case = seed_case().with_(name="renamed")  # no name is special
    steady = PlantSystem(case)
    wide = fault_scenario(case).post_fault  # the wide post-fault domain of roa train --system post-fault
    own = post_fault_system(case)
    assert steady.recipe["system"] == "pre-fault" and wide.recipe["system"] == "post-fault"
    for plant in (steady, wide, own):
        assert system_from_recipe(plant.recipe).fingerprint == plant.fingerprint
    # --case: the recipe's system of the given case, with the recorded post-fault half-width
    again = system_from_recipe(wide.recipe, seed_case())
    assert again.case.theta_halfwidth == POST_FAULT_THETA_HALFWIDTH and again.n_stages == wide.n_stages
    assert system_from_recipe(steady.recipe, seed_case()).fingerprint == PlantSystem(seed_case()).fingerprint
    # a plant of hand-made stages has none; the fault-on plant neither
    assert PlantSystem(case, steady.stages).recipe is None and fault_on_system(case).recipe is None
    with pytest.raises(CaseError, match="a plant recipe must be"):
        system_from_recipe({"system": "fault-on", "case": case.to_dict()})
    with pytest.raises(CaseError, match="a plant recipe must be"):
        system_from_recipe({"system": "pre-fault"})


def test_the_look_ahead_crosses_the_post_fault_switch_as_the_integrator_does():
    """The post-fault plant's look ahead through its ramp and across the switch to the constant stage
    (at 0.5 s) equals the tightly integrated state at that time, before, on and after the switch."""
    post = post_fault_system(seed_case())
    assert post.switch_times == (0.5,)
    z0 = torch.as_tensor(post.z0)
    z = z0 + torch.as_tensor(np.random.default_rng(5).uniform(-1, 1, (40, 4))) * torch.tensor([1.0, 5.0, 1.0, 5.0])
    for d in (0.3, 0.5, 0.8):
        ref = integrate(post, z, 0.0, d, rtol=1e-11, atol=1e-11, escape=False)
        assert (ref.status == 0).all()
        got = post.to_z(post.lookahead_state(z, d, 1600))
        torch.testing.assert_close(got, ref.z, rtol=0, atol=1e-7)
    # the steps are shared by the segments' lengths, at least one each; one stage takes them all
    calls = []
    real = post.rhs
    post.rhs = lambda t, x, st: (calls.append(int(st[0])), real(t, x, st))[1]
    try:
        post.lookahead_state(z[:2], 0.8, 8)
    finally:
        del post.rhs
    assert calls == [0] * 20 + [1] * 12  # 5 RK4 steps of the ramp, 3 after the switch
