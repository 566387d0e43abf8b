"""Network descriptions: nodal analysis against hand-derived two-ports, the eq. 8 fit, CSV scans,
the seed plant as a network, machine equivalents, and one named error per bad input."""

import copy
import math
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

from solvers import label, load_case
from solvers.plant.case import CaseError, PlantCase
from solvers.network.description import open_circuit_voltages, parse_description, port_scan
from solvers.case_files import case_from_dict, load_network_case
from solvers.network.reduction import case_dict_from_description, reduce_network
from solvers.network.scan import NonlinearBandWarning, Scan, fit_scan, read_scan_csv, write_scan_csv

CASES = Path(__file__).resolve().parents[3] / "cases"
F = np.array([5.0, 45.0, 50.0, 55.0, 500.0])
CONV = {"kp": 0.025, "ki": 1.5, "wmax": 2 * math.pi * 5, "imax": 1e4, "id": 5e3, "iq": 0.0}


def _case(buses, branches=(), cables=(), shunts=(), converters=(("P1", "A"),), strings=(), grid="G", **net):
    d = {
        "frequency": 50.0,
        "network": {"buses": list(buses), "grid": {"bus": grid, "v": 563.0}, "branch": [dict(b) for b in branches],
                    "cable": [dict(c) for c in cables], "shunt": [dict(s) for s in shunts],
                    "string": [copy.deepcopy(s) for s in strings], **net},
        "converter": [{"name": n, "bus": b, **CONV} for n, b in converters],
    }
    return d


def _br(name, a, b, R, L):
    return {"name": name, "from": a, "to": b, "R": R, "L": L}


# ----------------------------------------------------------------------------- two-ports by hand
def test_t_network_matches_hand_derived_impedances():
    # ports A and B, series arms Za (A-M), Zb (B-M), middle leg Zc (M-grid, shorted) || shunt C at M
    Ra, La, Rb, Lb, Rc, Lc, C = 1e-3, 2e-5, 3e-3, 1e-5, 5e-4, 4e-6, 2e-3
    d = _case(["A", "B", "M", "G"], [_br("a", "A", "M", Ra, La), _br("b", "B", "M", Rb, Lb), _br("c", "M", "G", Rc, Lc)],
              shunts=[{"name": "cm", "bus": "M", "C": C}],
              converters=(("P1", "A"), ("P2", "B")))
    scan = port_scan(parse_description(d), F)
    w = 2 * np.pi * F
    Za, Zb = Ra + 1j * w * La, Rb + 1j * w * Lb
    Zc = 1.0 / (1.0 / (Rc + 1j * w * Lc) + 1j * w * C)
    want = np.stack([np.stack([Za + Zc, Zc], -1), np.stack([Zc, Zb + Zc], -1)], -2)
    np.testing.assert_allclose(scan.Z, want, rtol=1e-12, atol=0)
    assert scan.ports == ("P1", "P2")


def test_pi_cable_section_matches_hand_derived_impedances():
    # a cable (one pi section) from port bus A to port bus B, B to the grid through Zg
    R, L, C, Rg, Lg = 2e-3, 3e-5, 5e-3, 1e-4, 2e-6
    d = _case(["A", "B", "G"], [_br("g", "B", "G", Rg, Lg)],
              cables=[{"name": "k", "from": "A", "to": "B", "R": R, "L": L, "C": C}], converters=(("P1", "A"), ("P2", "B")))
    scan = port_scan(parse_description(d), F)
    w = 2 * np.pi * F
    ys, yc, yg = 1 / (R + 1j * w * L), 0.5j * w * C, 1 / (Rg + 1j * w * Lg)
    Y = np.stack([np.stack([ys + yc, -ys], -1), np.stack([-ys, ys + yc + yg], -1)], -2)
    np.testing.assert_allclose(scan.Z, np.linalg.inv(Y), rtol=1e-12, atol=0)
    # two sections equal two one-section cables of half the totals in series
    d2 = copy.deepcopy(d)
    d2["network"]["cable"][0]["sections"] = 2
    d3 = _case(["A", "B", "X", "G"], [_br("g", "B", "G", Rg, Lg)],
               cables=[{"name": "k1", "from": "A", "to": "X", "R": R / 2, "L": L / 2, "C": C / 2},
                       {"name": "k2", "from": "X", "to": "B", "R": R / 2, "L": L / 2, "C": C / 2}],
               converters=(("P1", "A"), ("P2", "B")))
    np.testing.assert_allclose(port_scan(parse_description(d2), F).Z, port_scan(parse_description(d3), F).Z, rtol=1e-12)


def test_open_circuit_voltage_of_a_cable_rises_by_hand_formula():
    # grid -- Zg -- B -- pi cable -- A (port, open): V_A = V_B = v / (1 + Zg * (jwC))  (both halves of C see V)
    Rg, Lg, R, L, C = 1e-4, 2e-6, 2e-3, 3e-5, 0.5
    d = _case(["A", "B", "G"], [_br("g", "B", "G", Rg, Lg)],
              cables=[{"name": "k", "from": "A", "to": "B", "R": R, "L": L, "C": C}])
    w = 2 * np.pi * 50.0
    zs, zc = R + 1j * w * L, 1 / (0.5j * w * C)
    zb = 1 / (1 / zc + 1 / (zs + zc))          # seen from B into the cable
    vb = 563.0 * zb / (zb + Rg + 1j * w * Lg)
    va = vb * zc / (zs + zc)
    np.testing.assert_allclose(open_circuit_voltages(parse_description(d)), [va], rtol=1e-12)


# ----------------------------------------------------------------------------- the fit (eq. 8)
def test_fit_recovers_known_r_and_l_of_a_synthetic_scan():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 3))
    R = 1e-3 * (A @ A.T + 3 * np.eye(3))
    B = rng.normal(size=(3, 3))
    L = 1e-5 * (B @ B.T + 3 * np.eye(3))
    f = np.linspace(40.0, 60.0, 81)
    scan = Scan(f, R[None] + 2j * np.pi * f[:, None, None] * L[None], ("a", "b", "c"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fit = fit_scan(scan, 50.0)
    np.testing.assert_allclose(fit.R, R, rtol=1e-12)
    np.testing.assert_allclose(fit.L, L, rtol=1e-10)
    assert fit.relative_residual.max() < 1e-12 and fit.n_band == 41 and not fit.nonlinear


def test_resonance_near_the_fundamental_warns():
    # shunt C at the POC resonating with the grid inductance at 53 Hz
    Lg = 1.6e-6
    C = 1 / ((2 * np.pi * 53.0) ** 2 * Lg)
    d = _case(["A", "POC", "G"], [_br("t", "A", "POC", 2.5e-4, 1.8e-5), _br("g", "POC", "G", 6e-5, Lg)],
              shunts=[{"name": "filter", "bus": "POC", "C": C}])
    with pytest.warns(NonlinearBandWarning, match="not near-linear over 45 .. 55 Hz for Z11"):
        reduce_network(parse_description(d))
    # far from resonance (a small cable capacitance) the band is near-linear: no warning
    d["network"]["shunt"][0]["C"] = C * 1e-3
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        red = reduce_network(parse_description(d))
    assert red.fit.relative_residual.max() < 1e-3


def test_fit_needs_the_band_covered():
    f = np.linspace(46.0, 60.0, 30)
    scan = Scan(f, np.ones((30, 1, 1)) * (1e-3 + 1e-2j), ("a",))
    with pytest.raises(CaseError, match="not the fit band 45 .. 55 Hz"):
        fit_scan(scan, 50.0)
    scan = Scan(np.array([1.0, 45.0, 55.0, 100.0]), np.ones((4, 1, 1)) * (1e-3 + 1e-2j), ("a",))
    with pytest.raises(CaseError, match="2 point\\(s\\) in the fit band"):
        fit_scan(scan, 50.0)


# ----------------------------------------------------------------------------- seed plant as a network
def test_seed_network_reduces_to_the_seed_case(seed_case, seed_system):
    c = load_case(CASES / "seed_network.toml")
    np.testing.assert_allclose(c.network.R, seed_case.network.R, rtol=1e-9, atol=0)
    np.testing.assert_allclose(c.network.L, seed_case.network.L, rtol=1e-9, atol=0)
    np.testing.assert_allclose(c.network.E, seed_case.network.E, rtol=1e-9, atol=0)
    assert c.converters == seed_case.converters
    f, g = c.fault, seed_case.fault
    np.testing.assert_allclose(f.network.R, g.network.R, rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(f.network.L, g.network.L, rtol=1e-9, atol=1e-18)
    assert np.all(f.network.E == 0)
    for k in ("id", "iq", "iq_post", "ramp_rate"):
        np.testing.assert_array_equal(getattr(f, k), getattr(g, k))
    from solvers import PlantSystem

    s = PlantSystem(c)
    np.testing.assert_allclose(s.z0, seed_system.z0, rtol=0, atol=1e-12)
    z = np.random.default_rng(11).uniform(s.lower, s.upper, size=(2000, 4))
    np.testing.assert_array_equal(label(s, z, horizon=2.25, kind="tlroa"), label(seed_system, z, horizon=2.25, kind="tlroa"))


def test_csv_written_from_a_computed_scan_reads_back_to_the_same_case(tmp_path):
    path = CASES / "seed_network.toml"
    d = tomllib.loads(path.read_text())
    red = reduce_network(parse_description(d))
    write_scan_csv(red.full_scan, tmp_path / "scan.csv")
    back = read_scan_csv(tmp_path / "scan.csv")
    assert back.ports == ("WT", "STATCOM")
    np.testing.assert_array_equal(back.f, red.full_scan.f)
    np.testing.assert_array_equal(back.Z, red.full_scan.Z)
    a, b = load_case(path), load_network_case(path, scan=back)
    np.testing.assert_array_equal(a.network.R, b.network.R)
    np.testing.assert_array_equal(a.network.L, b.network.L)
    np.testing.assert_array_equal(a.network.E, b.network.E)
    # upper triangle only, header naming the entries by the usual convention
    lines = ["f_Hz,Z11_re,Z11_im,Z12_re,Z12_im,Z22_re,Z22_im"]
    for k, fk in enumerate(red.full_scan.f):
        Z = red.full_scan.Z[k]
        lines.append(",".join(repr(float(v)) for v in (fk, Z[0, 0].real, Z[0, 0].imag, Z[0, 1].real, Z[0, 1].imag,
                                                       Z[1, 1].real, Z[1, 1].imag)))
    (tmp_path / "upper.csv").write_text("\n".join(lines) + "\n")
    up = read_scan_csv(tmp_path / "upper.csv", ports=("WT", "STATCOM"))
    np.testing.assert_array_equal(up.Z, red.full_scan.Z)


# ----------------------------------------------------------------------------- machine equivalents
def _strings(units=(10, 10), cables=((2e-4, 1e-5, 0.0), (2e-4, 1e-5, 0.0))):
    out = []
    for k, (u, (R, L, C)) in enumerate(zip(units, cables)):
        out.append({"name": f"S{k + 1}", "to": "POC", "units": u, "transformer": {"R": 2.5e-4, "L": 1.8e-5},
                    "cable": {"R": R, "L": L, "C": C}, "converter": dict(CONV)})
    return out


def test_identical_strings_as_one_aggregate_are_paper_eq_4():
    Rg, Lg = 6e-5, 1.6e-6
    d = _case(["POC", "G"], [_br("g", "POC", "G", Rg, Lg)], strings=_strings(), converters=())
    one = PlantCase.from_dict(case_dict_from_description(d, equivalents="one"))
    # 20 turbines: transformer / 20, the two cables in parallel, the grid
    np.testing.assert_allclose(one.network.R, [[2.5e-4 / 20 + 2e-4 / 2 + Rg]], rtol=1e-12)
    np.testing.assert_allclose(one.network.L, [[1.8e-5 / 20 + 1e-5 / 2 + Lg]], rtol=1e-12)
    (c,) = one.converters
    assert c.name == "S1+S2" and c.imax == pytest.approx(20 * CONV["imax"]) and c.id == pytest.approx(20 * CONV["id"])
    each = PlantCase.from_dict(case_dict_from_description(d))
    assert each.n == 2 and each.network.R[0, 1] == pytest.approx(Rg, rel=1e-12)


def test_equivalents_of_different_strings_keep_symmetry_and_group_by_distance():
    d = _case(["POC", "G"], [_br("g", "POC", "G", 6e-5, 1.6e-6)],
              strings=_strings((8, 10, 12), ((1e-4, 5e-6, 1e-3), (5e-4, 2e-5, 3e-3), (1.1e-4, 6e-6, 1e-3))),
              converters=(("ST", "POC"),))
    d["network"]["buses"].append("STB")
    d["network"]["branch"].append(_br("st", "STB", "POC", 2.5e-4, 1.8e-5))
    d["converter"][0]["bus"] = "STB"
    desc = parse_description(d)
    red = reduce_network(desc, 2)
    assert red.groups == (("S1", "S3"), ("S2",), ("ST",))     # S1 and S3 have similar cables
    full = reduce_network(desc)
    T = red.T
    np.testing.assert_allclose(red.fit.R, T.T @ full.fit.R @ T, rtol=1e-12)   # the fit commutes with the merge
    np.testing.assert_allclose(red.fit.L, T.T @ full.fit.L @ T, rtol=1e-9)
    np.testing.assert_allclose(T[[0, 2], 0], [8 / 20, 12 / 20])
    assert np.allclose(red.fit.L, red.fit.L.T) and np.linalg.eigvalsh(red.fit.L).min() > 0
    with pytest.raises(CaseError, match="'S9' is not a string"):
        reduce_network(desc, [["S1", "S9"], ["S2", "S3"]])
    with pytest.raises(CaseError, match=r"string\(s\) \['S3'\] are in no group"):
        reduce_network(desc, [["S1"], ["S2"]])
    d["network"]["string"][1]["converter"]["kp"] = 0.05
    with pytest.raises(CaseError, match="'S1' and 'S2' cannot be one equivalent: their kp differ"):
        reduce_network(parse_description(d), "one")


# ----------------------------------------------------------------------------- bad input
def _ok():
    return _case(["A", "POC", "G"], [_br("t", "A", "POC", 2.5e-4, 1.8e-5), _br("g", "POC", "G", 6e-5, 1.6e-6)])


def test_bad_networks_give_one_line_errors_naming_the_element():
    cases = []
    d = _ok(); d["network"]["buses"].append("LOST"); cases.append((d, "bus 'LOST' is isolated"))
    d = _ok(); d["converter"][0]["bus"] = "NOWHERE"; cases.append((d, "converter 'P1': bus 'NOWHERE' is not in network.buses"))
    d = _ok(); del d["converter"][0]["bus"]; cases.append((d, r"converter 'P1' is missing field\(s\) \['bus'\]"))
    d = _ok(); d["network"]["branch"][0]["R"] = -1e-3; cases.append((d, "branch 't'.R must be non-negative, got -0.001"))
    d = _ok(); d["network"]["branch"][1]["L"] = -1e-6; cases.append((d, "branch 'g'.L must be non-negative"))
    d = _ok(); d["network"]["branch"][0].update(R=0.0, L=0.0); cases.append((d, "branch 't' has R = L = 0"))
    d = _ok(); d["network"]["shunt"] = [{"name": "c", "bus": "POC", "C": -1.0}]; cases.append((d, "shunt 'c'.C must be non-negative"))
    d = _ok(); d["network"]["buses"] += ["X", "Y"]; d["network"]["branch"].append(_br("xy", "X", "Y", 1e-3, 0.0))
    cases.append((d, "bus 'X' has no series path"))
    d = _ok(); d["converter"][0]["bus"] = "G"; cases.append((d, "converter 'P1' is on the grid source bus 'G'"))
    d = _ok(); d["network"]["grid"]["bus"] = "Q"; cases.append((d, "network.grid: bus 'Q' is not in network.buses"))
    d = _ok(); d["network"]["branch"][0]["X"] = 1; cases.append((d, r"branch 't' has unknown field\(s\) \['X'\]"))
    # a number field takes a number only: no strings, no booleans
    d = _ok(); d["network"]["branch"][0]["R"] = "0.06e-3"; cases.append((d, r"branch 't'.R must be a number, got '0.06e-3'"))
    d = _ok(); d["network"]["grid"]["v"] = True; cases.append((d, "network.grid.v must be a number, got True"))
    d = _ok(); d["network"]["grid"]["phase"] = "0.5"; cases.append((d, "network.grid.phase must be a number, got '0.5'"))
    d = _ok(); d["network"]["cable"] = [{"name": "k", "from": "A", "to": "POC", "R": 1e-4, "L": 1e-6, "C": 1e-7,
                                         "sections": 100000}]
    cases.append((d, "sections = 100000 is more than 1000 pi sections"))
    for d, match in cases:
        with pytest.raises(CaseError, match=match) as ei:
            case_from_dict(d)
        assert "\n" not in str(ei.value)


def test_the_plants_own_from_dict_points_a_description_to_the_case_files():
    with pytest.raises(CaseError, match=r"is a network description.*solvers.case_from_dict") as ei:
        PlantCase.from_dict(_ok())
    assert "\n" not in str(ei.value)
    assert case_from_dict(_ok()).n == 1


def test_singular_nodal_matrix_is_an_error_naming_the_bus():
    # lossless L to the grid in parallel with a C at bus X, resonant exactly at 50 Hz: Y(50 Hz) = 0 at X
    L = 1e-3
    C = 1 / ((2 * np.pi * 50.0) ** 2 * L)
    d = _case(["X", "G"], [_br("l", "X", "G", 0.0, L)], shunts=[{"name": "c", "bus": "X", "C": C}],
              converters=(("P1", "X"),))
    with pytest.raises(CaseError, match="nodal matrix is singular at f = 50 Hz .*bus 'X'"):
        port_scan(parse_description(d), np.array([40.0, 50.0, 60.0]))


def test_bad_scan_files_give_one_line_errors(tmp_path):
    p = tmp_path / "s.csv"
    good = ["f_Hz,Z11_re,Z11_im,Z12_re,Z12_im,Z21_re,Z21_im,Z22_re,Z22_im"]
    for fk in np.linspace(40, 60, 21):
        x = 2 * np.pi * fk * 1e-5
        good.append(f"{fk},1e-3,{x},1e-4,{x / 10},1e-4,{x / 10},2e-3,{2 * x}")
    bad = [
        (["f_Hz,Z11_re,Z11_im,Z22_re,Z22_im"] + [ln.rsplit(",", 6)[0].split(",", 1)[0] + ",1,2,3,4" for ln in good[1:]],
         "entry Z12_re is missing"),
        ([good[0]] + good[1:5] + [good[3]] + good[6:], "frequency does not increase at line 6"),
        ([good[0]] + [ln.replace(",1e-4,", ",2e-4,", 1) if i == 3 else ln for i, ln in enumerate(good[1:])],
         "Z12 = .* but Z21 = .* at f = 43 Hz: a passive network's scan is symmetric"),
        (["Zx,Z11_re"] + good[1:], "the first column must be the frequency"),
        ([good[0].replace("Z22_im", "Z22_abs")] + good[1:], "column 9 'Z22_abs' is not"),
        ([good[0]] + [good[1] + ",7"] + good[2:], "line 2 has 10 values, the header 9"),
    ]
    for lines, match in bad:
        p.write_text("\n".join(lines) + "\n")
        with pytest.raises(CaseError, match=match) as ei:
            read_scan_csv(p)
        assert "\n" not in str(ei.value)
    p.write_text("\n".join(good) + "\n")
    with pytest.raises(CaseError, match="covers 40 .. 60 Hz, not the fit band 35 .. 65 Hz"):
        fit_scan(read_scan_csv(p), 50.0, half_band=15.0)
    with pytest.raises(CaseError, match="cannot read scan file"):
        read_scan_csv(tmp_path / "missing.csv")


# ----------------------------------------------------------------------------- roa network, dimension 8
def test_network_report_writes_scan_fit_figure_and_case(tmp_path):
    from solvers.network.report import network_report
    from solvers.plant.case import save_case

    rep = network_report(CASES / "seed_network.toml", tmp_path / "net")
    text = rep.summary()
    assert "state dimension 4" in text and "Z12" in text and "warning" not in text
    for k in ("scan_csv", "fit_json", "figure", "case_toml"):
        assert rep.files[k].exists()
    back = load_case(rep.files["case_toml"])
    np.testing.assert_array_equal(back.network.L, rep.case.network.L)
    # port matrices checked against the scan just written
    save_case(load_case(CASES / "seed_network.toml"), tmp_path / "m.toml")
    rep2 = network_report(tmp_path / "m.toml", tmp_path / "net2", scan=rep.files["scan_csv"])
    assert rep2.source == "matrices+scan" and rep2.typed["max_relative_difference"] < 1e-12
    with pytest.raises(CaseError, match="nothing to scan"):
        network_report(tmp_path / "m.toml", tmp_path / "net3")


def test_three_strings_at_dimension_8_and_as_one_aggregate():
    from solvers import PlantSystem, lyapunov_ellipsoid, reverse_time_tlroa

    for eq, dim in (("one", 4), (None, 8)):
        case = load_network_case(CASES / "three_strings.toml", equivalents=eq)
        s = PlantSystem(case)
        assert s.dim == dim and np.all(s.eigenvalues.real < 0)
    ell = lyapunov_ellipsoid(s, level=case.level)
    res = reverse_time_tlroa(s, 2.25, 4, ellipsoid=ell, n_samples=5, rtol=1e-6, atol=1e-8)
    assert res.boundary.shape[1] == 8 and len(res.interior)
    z = np.vstack([res.interior[:10], np.random.default_rng(0).uniform(s.lower, s.upper, (30, 8))])
    y = label(s, z, horizon=2.25, kind="tlroa", ellipsoid=ell)
    assert y[:10].sum() >= 9 and y.shape == (40,)


def test_the_three_string_fault_is_the_seed_fault_per_string():
    """Its [fault]: each string's iq at 1 pu of its turbines, its id ramping back at 2 pu/s, the STATCOM at 1 pu
    reactive throughout, summed per equivalent; cleared at 0.1 s the plant settles, at 0.4 s it does not
    (ground-truth CCT 233.6 ms, benchmarks/README.md)."""
    from solvers import fault_scenario
    from solvers.faults.clearing import clearing_outcomes

    for eq in ("one", None):
        case = load_network_case(CASES / "three_strings.toml", equivalents=eq)
        f, wt = case.fault, case.converters[:-1]
        np.testing.assert_allclose(f.iq, [c.imax for c in case.converters], rtol=1e-12)
        np.testing.assert_allclose(f.iq_post, [0.0] * len(wt) + [case.converters[-1].imax], rtol=1e-12)
        np.testing.assert_allclose(f.ramp_rate[:-1], [2 * c.imax for c in wt], rtol=1e-12)
        assert f.ramp_rate[-1] == 0 and not f.id.any() and not f.network.E.any()
    sc = fault_scenario(case)
    assert sc.post_fault.dim == 8 and sc.post_fault.switch_times == (0.5,)  # the ramp of 1 pu at 2 pu/s
    assert clearing_outcomes(sc, [0.1, 0.4]).stable.tolist() == [True, False]


def test_eleven_strings_at_dimension_24_and_as_one_aggregate():
    """The shipped d = 24 case: eleven strings of two turbines and the STATCOM on one collector network."""
    from solvers import PlantSystem, lyapunov_ellipsoid, reverse_time_tlroa

    for eq, dim in (("one", 4), (None, 24)):
        case = load_network_case(CASES / "eleven_strings.toml", equivalents=eq)
        s = PlantSystem(case)
        assert s.dim == dim and np.all(s.eigenvalues.real < 0)
    assert case.name == "eleven-strings" and len(case.converters) == 12
    ell = lyapunov_ellipsoid(s, level=case.level)
    res = reverse_time_tlroa(s, 2.25, 4, ellipsoid=ell, n_samples=5, rtol=1e-6, atol=1e-8)
    assert res.boundary.shape[1] == 24 and len(res.interior)
    y = label(s, res.interior[:10], horizon=2.25, kind="tlroa", ellipsoid=ell)
    assert y.sum() >= 9


@pytest.mark.parametrize("old, new, match", [
    ("units = 20 ", "units = true ", "string 'WT'.units must be a number, got True"),
    ("units = 20 ", 'units = "20" ', "string 'WT'.units must be a number, got '20'"),
])
def test_string_units_take_a_number_only(tmp_path, old, new, match):
    text = (CASES / "seed_network.toml").read_text()
    assert old in text
    (tmp_path / "c.toml").write_text(text.replace(old, new))
    with pytest.raises(CaseError, match=match):
        load_case(tmp_path / "c.toml")


def test_a_scan_with_shuffled_frequencies_is_refused_not_fitted():
    f = np.linspace(40.0, 60.0, 21)
    Z = (1e-3 + 2j * np.pi * f * 1e-5)[:, None, None] * np.ones((1, 1, 1))
    fit = fit_scan(Scan(f, Z, ("P",)), 50.0)
    assert fit.L[0, 0] == pytest.approx(1e-5)
    order = np.random.default_rng(0).permutation(len(f))
    with pytest.raises(CaseError, match=r"frequencies must increase strictly: f\[\d+\] = .* Hz follows"):
        Scan(f[order], Z[order], ("P",))
    with pytest.raises(CaseError, match="1 port name"):
        Scan(f, np.ones((21, 2, 2), complex), ("P",))


@pytest.mark.parametrize("sep, decimal, encoding, bom", [
    (";", ",", "latin-1", False),     # PowerFactory / a European spreadsheet
    ("\t", ".", "utf-8", True),       # tab separated with a byte-order mark
    (" ", ".", "utf-8", False),       # space separated
    (";", ".", "utf-8", False),
])
def test_scan_csvs_as_tools_write_them(tmp_path, sep, decimal, encoding, bom):
    f = np.linspace(40.0, 60.0, 11)
    Z = (1e-3 + 2j * np.pi * f * 1e-5)[:, None, None] * np.ones((1, 1, 1))
    ref = tmp_path / "ref.csv"
    write_scan_csv(Scan(f, Z, ("P",)), ref)
    lines = ref.read_text().splitlines()
    out = ["# Impedanz-Scan, Zähler ° (Latin-1 text)" if encoding == "latin-1" else lines[0]]
    out += [sep.join(v.replace(".", decimal) if decimal == "," else v for v in ln.split(",")) for ln in lines[1:]]
    text = ("\ufeff" if bom else "") + "\n".join(out) + "\n"
    path = tmp_path / "scan.csv"
    path.write_bytes(text.encode(encoding))
    back = read_scan_csv(path, ports=("P",))
    np.testing.assert_allclose(back.f, f)
    np.testing.assert_allclose(back.Z, Z, rtol=1e-12)


def test_scan_files_that_are_no_text_are_named():
    with pytest.raises(CaseError, match="scan file /dev/zero is larger than 65536 KiB"):
        read_scan_csv("/dev/zero")


def test_a_bus_named_like_a_strings_mv_side_is_named_not_singular(tmp_path):
    text = (CASES / "seed_network.toml").read_text()
    old = 'buses = ["POC", "ST", "GRID"]'
    assert old in text
    (tmp_path / "c.toml").write_text(text.replace(old, 'buses = ["POC", "ST", "GRID", "WT/MV"]'))
    with pytest.raises(CaseError, match=r"string 'WT' makes the bus 'WT/MV' .* which network.buses already lists"):
        load_case(tmp_path / "c.toml")
