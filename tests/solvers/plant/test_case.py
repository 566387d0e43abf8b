"""Plant cases: the seed numbers, the TOML round trip, and one named error per invalid field."""

import copy
import math

import numpy as np
import pytest

from solvers.case_files import load_case
from solvers.plant.case import I_PK, N_WT, V_PK, CaseError, Converter, PlantCase, save_case, seed_case


@pytest.fixture
def d0():
    return copy.deepcopy(seed_case().to_dict())


def _err(d, match):
    with pytest.raises(CaseError, match=match):
        PlantCase.from_dict(d)


# ----------------------------------------------------------------------------- seed numbers
def test_seed_numbers_match_model_md():
    c = seed_case()
    vpk = 690.0 * math.sqrt(2.0 / 3.0)
    ipk = 12e6 / (1.5 * vpk)
    assert vpk == pytest.approx(563.38, abs=0.005) and ipk == pytest.approx(14.20e3, abs=5)
    assert V_PK == pytest.approx(vpk, rel=1e-15) and I_PK == pytest.approx(ipk, rel=1e-15) and N_WT == 20
    # Z11 = WT transformer / N + collector + POC-to-grid; Z22 = STATCOM transformer + POC-to-grid; Z12 = POC-to-grid
    R11 = 0.25e-3 / 20 + 0.008e-3 + 0.06e-3
    L11 = 0.018e-3 / 20 + 0.30e-6 + 1.6e-6
    R22 = 0.25e-3 + 0.06e-3
    L22 = 0.018e-3 + 1.6e-6
    R12, L12 = 0.06e-3, 1.6e-6
    np.testing.assert_allclose(c.network.R, [[R11, R12], [R12, R22]], rtol=1e-14, atol=0)
    np.testing.assert_allclose(c.network.L, [[L11, L12], [L12, L22]], rtol=1e-14, atol=0)
    assert L11 == pytest.approx(2.8e-6, rel=1e-12) and L22 == pytest.approx(19.6e-6, rel=1e-12)
    np.testing.assert_allclose(c.network.E, [vpk + 0j, vpk + 0j], rtol=1e-15)
    assert c.frequency == 50.0 and c.w0 == pytest.approx(2 * math.pi * 50)
    wt, st = c.converters
    assert (wt.name, st.name) == ("WT", "STATCOM")
    assert wt.id == pytest.approx(20 * ipk, rel=1e-14) and wt.iq == 0.0
    assert st.id == 0.0 and st.iq == pytest.approx(ipk, rel=1e-14)
    for conv in (wt, st):
        assert conv.kp == 0.025 and conv.ki == 1.5
        assert conv.wmax == pytest.approx(2 * math.pi * 5, rel=1e-15)
    assert wt.imax == pytest.approx(20 * ipk) and st.imax == pytest.approx(ipk)
    assert (c.level, c.horizon, c.theta_halfwidth, c.w_fraction) == (1e-3, 2.25, 2 * math.pi, 0.95)


def test_seed_fault_matches_model_md():
    c = seed_case()
    vpk = 690.0 * math.sqrt(2.0 / 3.0)
    ipk = 12e6 / (1.5 * vpk)
    f = c.fault
    # fault-on network: E = 0, Z11 = WT transformer/N + collector, Z22 = STATCOM transformer, Z12 = 0
    np.testing.assert_allclose(f.network.R, [[0.25e-3 / 20 + 0.008e-3, 0], [0, 0.25e-3]], rtol=1e-14, atol=0)
    np.testing.assert_allclose(f.network.L, [[0.018e-3 / 20 + 0.30e-6, 0], [0, 0.018e-3]], rtol=1e-14, atol=0)
    assert np.all(f.network.E == 0)
    np.testing.assert_allclose(f.id, [0, 0])
    np.testing.assert_allclose(f.iq, [20 * ipk, ipk], rtol=1e-14)
    np.testing.assert_allclose(f.iq_post, [0, ipk], rtol=1e-14)
    # 2 pu/s per turbine, i.e. about 28.4 kA/s, times N
    assert 2 * ipk == pytest.approx(28.4e3, rel=1e-3)
    np.testing.assert_allclose(f.ramp_rate, [20 * 2 * ipk, 0.0], rtol=1e-14)


# ----------------------------------------------------------------------------- TOML
def test_save_load_round_trip(tmp_path):
    c = seed_case()
    p = tmp_path / "seed.toml"
    save_case(c, p)
    back = load_case(p)
    assert back.to_dict() == c.to_dict()
    assert back.name == "seed" and back.fault is not None
    np.testing.assert_array_equal(back.network.L, c.network.L)
    # again, with a case that has no fault and non-default analysis settings
    d = c.to_dict()
    del d["fault"]
    d["analysis"]["w_fraction"] = 0.5
    d["network"]["E_q"] = [1.25, -3.5]
    c2 = PlantCase.from_dict(d, source="x")
    save_case(c2, tmp_path / "b.toml")
    back2 = load_case(tmp_path / "b.toml")
    assert back2.to_dict() == c2.to_dict() and back2.fault is None and back2.w_fraction == 0.5


def test_missing_file(tmp_path):
    with pytest.raises(CaseError, match="cannot read case file .*nope.toml"):
        load_case(tmp_path / "nope.toml")


def test_invalid_toml(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("name = 'x'\n[network\nR = 1\n")
    with pytest.raises(CaseError, match="bad.toml is not valid TOML"):
        load_case(p)


def test_load_names_the_file(tmp_path):
    c = seed_case()
    p = tmp_path / "mycase.toml"
    save_case(c, p)
    p.write_text(p.read_text().replace("kp = 0.025", "kp = 0.025\nkpp = 1.0", 1))
    with pytest.raises(CaseError, match=r"mycase.toml: converter 'WT' has unknown field\(s\) \['kpp'\]"):
        load_case(p)


# ----------------------------------------------------------------------------- one message per field
def test_non_symmetric_L(d0):
    d0["network"]["L"][0][1] = 2e-6
    _err(d0, r"network.L must be symmetric: network.L\[0,1\] = 2e-06")


def test_negative_L_diagonal(d0):
    d0["network"]["L"][1][1] = -1e-6
    _err(d0, r"network.L\[1,1\] must be positive")


def test_negative_R_diagonal(d0):
    d0["network"]["R"][0][0] = -1e-6
    _err(d0, r"network.R\[0,0\] must not be negative")


def test_non_psd_R(d0):
    d0["network"]["R"] = [[1e-3, 2e-3], [2e-3, 1e-3]]
    _err(d0, "network.R must be positive semi-definite")


def test_non_psd_L(d0):
    d0["network"]["L"] = [[1e-6, 2e-6], [2e-6, 1e-6]]
    _err(d0, "network.L must be positive semi-definite")


def test_wrong_matrix_size(d0):
    d0["network"]["R"] = np.eye(3).tolist()
    _err(d0, r"network.R is 3 x 3 \(3 ports\) but 2 \[\[converter\]\] table\(s\) are given")


def test_ragged_matrix(d0):
    d0["network"]["L"] = [[1e-6], [1e-6, 2e-6]]
    _err(d0, "network.L must be a numeric 2 x 2 matrix")


def test_E_wrong_length(d0):
    d0["network"]["E_d"] = [1.0, 2.0, 3.0]
    _err(d0, "network.E_d must have 2 entries")


def test_fault_network_named(d0):
    d0["fault"]["network"]["L"][0][0] = 0.0
    _err(d0, r"fault.network.L\[0,0\] must be positive")


@pytest.mark.parametrize("key", ["kp", "ki", "wmax", "imax", "id", "iq"])
def test_missing_converter_field(d0, key):
    del d0["converter"][1][key]
    _err(d0, rf"converter 'STATCOM' is missing field\(s\) \['{key}'\]")


@pytest.mark.parametrize("key", ["kp", "ki", "wmax", "imax"])
def test_non_positive_converter_field(d0, key):
    d0["converter"][0][key] = 0.0
    _err(d0, rf"converter 'WT'.{key} must be positive")


def test_current_exceeds_imax(d0):
    d0["converter"][1]["iq"] = 1.5 * d0["converter"][1]["imax"]
    _err(d0, r"converter 'STATCOM': \|current\| = .* A exceeds imax")
    with pytest.raises(CaseError, match="exceeds imax"):
        Converter("c", 0.1, 1.0, 30.0, imax=100.0, id=80.0, iq=61.0)  # |I| = 100.6
    Converter("c", 0.1, 1.0, 30.0, imax=100.0, id=80.0, iq=60.0)  # |I| = 100 exactly: allowed


def test_fault_current_exceeds_imax(d0):
    d0["fault"]["iq"] = [1e9, 0.0]
    _err(d0, r"fault currents of converter 'WT': \|current\|")
    d1 = copy.deepcopy(seed_case().to_dict())
    d1["fault"]["iq_post"] = [0.0, 1e9]
    _err(d1, r"post-fault currents of converter 'STATCOM'")


@pytest.mark.parametrize("wf", [0.0, 1.0, -0.5, 1.5])
def test_w_fraction_outside_unit_interval(d0, wf):
    d0["analysis"]["w_fraction"] = wf
    _err(d0, r"analysis.w_fraction must lie in \(0, 1\)")


@pytest.mark.parametrize("key", ["level", "horizon", "theta_halfwidth"])
def test_non_positive_analysis_field(d0, key):
    d0["analysis"][key] = -1.0
    _err(d0, rf"analysis.{key} must be positive")


def test_unknown_top_level_field(d0):
    d0["colour"] = "blue"
    _err(d0, r"unknown top-level field\(s\) \['colour'\]")


def test_unknown_converter_field(d0):
    d0["converter"][0]["kd"] = 1.0
    _err(d0, r"converter 'WT' has unknown field\(s\) \['kd'\]")


def test_unknown_analysis_field(d0):
    d0["analysis"]["levle"] = 1e-3
    _err(d0, r"analysis has unknown field\(s\) \['levle'\]")


@pytest.mark.parametrize("where", ["network", "fault", "fault.network"])
def test_unknown_field_in_network_and_fault(d0, where):
    table = d0
    for part in where.split("."):
        table = table[part]
    table["typo"] = 1.0
    _err(d0, r"unknown field\(s\) \['typo'\]")


@pytest.mark.parametrize(
    "path,value,match",
    [
        (("converter", 0, "kp"), "abc", r"converter 'WT'.kp must be a number, got 'abc'"),
        (("converter", 1, "iq"), [1.0], r"converter 'STATCOM'.iq must be a number"),
        (("frequency",), "fifty", "frequency must be a number"),
        (("analysis", "level"), "small", "analysis.level must be a number"),
        (("analysis", "horizon"), float("nan"), "analysis.horizon must be finite"),
        (("network", "R"), [["a", 1.0], [1.0, 1.0]], "network.R must be a numeric 2 x 2 matrix"),
        (("network", "L"), [[float("inf"), 0.0], [0.0, 1.0]], "network.L must be finite"),
    ],
)
def test_non_numeric_values(d0, path, value, match):
    t = d0
    for p in path[:-1]:
        t = t[p]
    t[path[-1]] = value
    _err(d0, match)


@pytest.mark.parametrize(
    "path,name",
    [(("network", "E_d"), "network.E_d"), (("network", "E_q"), "network.E_q"), (("fault", "id"), "fault.id"),
     (("fault", "ramp_rate"), "fault.ramp_rate")],
)
def test_non_numeric_vectors_are_named(d0, path, name):
    d0[path[0]][path[1]] = ["a", 1.0]
    _err(d0, name)


def test_analysis_not_a_table(d0):
    d0["analysis"] = 3
    _err(d0, "analysis")


def test_tables_of_wrong_type(d0):
    d = copy.deepcopy(d0)
    d["network"] = 3
    _err(d, "network must be a table")
    d = copy.deepcopy(d0)
    d["converter"] = {"kp": 1.0}
    _err(d, r"\[\[converter\]\] must be a non-empty array of tables")
    d = copy.deepcopy(d0)
    d["converter"] = []
    _err(d, r"\[\[converter\]\] must be a non-empty array of tables")
    d = copy.deepcopy(d0)
    d["fault"] = 3
    _err(d, "fault must be a table")
    d = copy.deepcopy(d0)
    del d["network"]
    _err(d, r"missing field\(s\) \['network'\]")
    with pytest.raises(CaseError, match="a case must be a table"):
        PlantCase.from_dict([1, 2])


def test_converter_count_differs_from_ports(d0):
    c = seed_case()
    extra = Converter("third", 0.025, 1.5, 30.0, imax=1.0, id=0.0, iq=0.0)
    with pytest.raises(CaseError, match="network has 2 ports but 3 converters are given"):
        c.with_(converters=c.converters + (extra,))
    with pytest.raises(CaseError, match="network has 2 ports but 1 converters are given"):
        c.with_(converters=c.converters[:1])
    # from a file the size of the matrices is checked against the number of [[converter]] tables
    d0["converter"].append(dict(d0["converter"][1], name="third"))
    _err(d0, r"network.R is 2 x 2 \(2 ports\) but 3 \[\[converter\]\] table\(s\) are given")


def test_duplicate_converter_names(d0):
    d0["converter"][1]["name"] = "WT"
    _err(d0, "converter names must be unique")


@pytest.mark.parametrize("key", ["id", "iq", "iq_post", "ramp_rate"])
def test_fault_field_wrong_length(d0, key):
    d0["fault"][key] = [0.0, 0.0, 0.0]
    _err(d0, rf"fault.{key} must have 2 entries \(one per converter\), got 3")


def test_fault_missing_and_negative_fields(d0):
    d = copy.deepcopy(d0)
    del d["fault"]["iq"]
    _err(d, r"fault is missing field\(s\) \['iq'\]")
    d = copy.deepcopy(d0)
    del d["fault"]["network"]["L"]
    _err(d, r"fault.network is missing field\(s\) \['L'\]")
    d = copy.deepcopy(d0)
    d["fault"]["ramp_rate"] = [-1.0, 0.0]
    _err(d, "fault.ramp_rate must not be negative")
    d = copy.deepcopy(d0)
    d["fault"]["network"]["R"] = np.eye(3).tolist()
    _err(d, r"fault.network.R must be 2 x 2")
    # optional fields take their defaults: iq_post = the operating iq, no ramp
    d = copy.deepcopy(d0)
    del d["fault"]["iq_post"], d["fault"]["ramp_rate"]
    c = PlantCase.from_dict(d)
    np.testing.assert_array_equal(c.fault.iq_post, [cv.iq for cv in c.converters])
    np.testing.assert_array_equal(c.fault.ramp_rate, [0.0, 0.0])


def test_defaults_from_a_minimal_table():
    d = {
        "network": {"R": [[1e-3]], "L": [[1e-5]], "E_d": [500.0]},
        "converter": [{"kp": 0.02, "ki": 1.0, "wmax": 30.0, "imax": 1e3, "id": 500.0, "iq": 0.0}],
    }
    c = PlantCase.from_dict(d, source="mini")
    assert c.name == "mini" and c.frequency == 50.0 and c.converters[0].name == "converter1"
    assert (c.level, c.horizon, c.theta_halfwidth, c.w_fraction) == (1e-3, 2.25, 2 * math.pi, 0.95)
    assert c.network.E[0] == 500.0 + 0j and c.fault is None and c.n == 1
