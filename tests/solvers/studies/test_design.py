"""Studies: the description, its checks, the table, the chart and ``roa study``."""

import csv
import math

import numpy as np
import pyarrow.parquet as pq  # a test extra (pyproject.toml): a broken install fails, not skips
import pytest
from anchors import SEED_CCT
from roa_cli import assert_one_line_error, run_main

from solvers.faults.clearing import clearing_windows
from solvers.faults.scenario import fault_scenario
from solvers.plant.case import seed_case
from solvers.studies import MAX_STUDY_POINTS, StudyError, load_study, set_field, study, study_from_dict
from solvers.studies import plot_cct
from solvers.studies.share import stable_shares
from solvers.plant.model import PlantSystem
from solvers.region.ellipsoid import lyapunov_ellipsoid
from solvers.region.labels import label_details


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


SMALL = """
name = "small"
case = "seed"
[clearing]
t_max = 1.2
resolution = 0.1
tol = 1e-3
horizon = 4.0
[[vary]]
field = "converter.kp"
values = [0.02, 0.035]
[[vary]]
field = "network.E_d.0"
values = [563.382640840131, 60.0]
[stable_share]
n = 300
"""


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    path = _write(tmp_path_factory.mktemp("study"), SMALL)
    return path, study(path)


def test_rows_equal_one_call_per_point(small):
    """Four points: two PLL gains, each at the seed's grid voltage and at one with no equilibrium."""
    path, table = small
    spec = load_study(path)
    assert len(table) == 4
    assert list(table.columns["status"]) == ["ok", "no equilibrium", "ok", "no equilibrium"]
    assert "equilibrium" in table.messages[1].lower() or "Newton" in table.messages[1]
    for i, case in enumerate(spec.cases()):
        if table.columns["status"][i] != "ok":
            assert np.isnan(table.columns["cct"][i]) and table.results[i] is None
            continue
        want = clearing_windows(fault_scenario(case), spec.t_max, spec.resolution, tol=spec.tol, horizon=spec.horizon)
        assert table.columns["cct"][i] == pytest.approx(1e3 * want.cct, abs=1e-9)
        assert table.results[i].windows == want.windows
        assert case.converters[0].kp == case.converters[1].kp == spec.points()[i, 0]
    assert table.columns["cct"][0] != table.columns["cct"][2]


def test_stable_share_is_monte_carlo_labels_of_each_point(small):
    """The share column against each point's own labels of the same points; NaN without an equilibrium."""
    path, table = small
    cases = load_study(path).cases()
    share, se = table.columns["stable_share"], table.columns["stable_share_se"]
    assert np.isnan(share[[1, 3]]).all() and np.isnan(se[[1, 3]]).all()
    for k in (0, 2):
        m = PlantSystem(cases[k])
        z = np.random.default_rng([0, (0, 2).index(k)]).uniform(m.lower, m.upper, (300, m.dim))
        own = label_details(m, z, cases[k].horizon, "tlroa", ellipsoid=lyapunov_ellipsoid(m, level=cases[k].level))
        assert share[k] == own.labels.mean() and 0 < share[k] < 1
        assert se[k] == pytest.approx(np.sqrt(share[k] * (1 - share[k]) / 300))
    with pytest.raises(ValueError, match="more than 20,000,000"):
        stable_shares([PlantSystem(cases[0])] * 3, 10_000_000)


def test_csv_and_chart(small, tmp_path):
    _, table = small
    p = table.to_csv(tmp_path / "t.csv")
    rows = list(csv.reader(p.open()))
    assert rows[0][:4] == ["converter.kp [rad/(V s)]", "network.E_d.0 [V]", "status", "cct [ms]"]
    assert len(rows) == 5 and rows[2][3] == "" and float(rows[1][3]) == pytest.approx(table.columns["cct"][0])
    back = pq.read_table(table.to_parquet(tmp_path / "t.parquet")).to_pydict()
    assert list(back) == table.header() and back["status"] == list(table.columns["status"])
    np.testing.assert_array_equal(back["cct [ms]"], table.columns["cct"])
    fig = plot_cct(table, tmp_path / "cct.png")
    assert (tmp_path / "cct.png").stat().st_size > 0 and fig.axes
    fig = plot_cct(table, fields=["converter.kp"])
    assert len(fig.axes) == 1
    with pytest.raises(ValueError, match="'cct.x' is not a column"):
        plot_cct(table, fields=["cct.x"])


def test_fields_reach_into_the_case():
    d = seed_case().to_dict()
    set_field(d, "converter.WT.kp", 0.04)
    set_field(d, "fault.ramp_rate.WT", 1e5)
    set_field(d, "network.R.0.1", 7e-5)
    set_field(d, "converter.ki", 2.0)
    assert [c["kp"] for c in d["converter"]] == [0.04, 0.025]
    assert [c["ki"] for c in d["converter"]] == [2.0, 2.0]
    assert d["fault"]["ramp_rate"][0] == 1e5 and d["network"]["R"][0][1] == 7e-5
    for path, msg in (("converter.kpp", "the case has no 'kpp' here (it has: id, imax, iq, ki, kind, kp, name, wmax)"),
                      ("fault.ramp_rate", "holds 2 values: name one (fault.ramp_rate.WT)"),
                      ("fault.ramp_rate.GEN", "'GEN' is neither a converter (WT, STATCOM) nor an index 0..1"),
                      ("converter.WT.name", "is not a number in the case"),
                      ("grid.scr", "the case has no 'grid' here")):
        with pytest.raises(StudyError, match=msg.replace("(", r"\(").replace(")", r"\)").replace(".", r"\.")):
            set_field(seed_case().to_dict(), path, 1.0)


def test_sobol_design():
    s = study_from_dict({"design": {"kind": "sobol", "n": 16, "seed": 3},
                         "vary": [{"field": "converter.kp", "from": 0.01, "to": 0.05, "spacing": "log"},
                                  {"field": "converter.ki", "from": 1.0, "to": 2.0}]})
    p = s.points()
    assert p.shape == (16, 2) and s.n_points == 16
    assert np.all((p[:, 0] >= 0.01) & (p[:, 0] <= 0.05) & (p[:, 1] >= 1.0) & (p[:, 1] <= 2.0))
    np.testing.assert_array_equal(p, s.points())
    assert len({round(x, 12) for x in p[:, 0]}) == 16


@pytest.mark.parametrize("text, msg", [
    ('[[vary]]\nfield = "converter.kp"\nvalues = [-0.01]', "point 0 (converter.kp = -0.01)"),
    ('[[vary]]\nfield = "converter.kpp"\nvalues = [0.01]', "the case has no 'kpp' here"),
    ('color = 1\n[[vary]]\nfield = "converter.kp"\nvalues = [0.01]', "unknown key 'color'"),
    ('', "nothing varies"),
    ('[[vary]]\nfield = "converter.kp"\nvalues = [0.01]\nfrom = 1', "give values or from/to/n, not both"),
    ('[[vary]]\nfield = "converter.kp"\nfrom = -1\nto = 1\nn = 3\nspacing = "log"', "a log spacing needs"),
    ('[[vary]]\nfield = "converter.kp"\nfrom = 0.01\nto = 1\nn = 0', "n must be a positive integer"),
    ('[[vary]]\nfield = "converter.kp"\nfrom = 0.01\nto = "x"\nn = 3', "to must be a finite number"),
    ('[design]\nkind = "sobol"\nn = 4\n[[vary]]\nfield = "converter.kp"\nvalues = [1.0]', "takes a range"),
    ('[design]\nkind = "random"\n[[vary]]\nfield = "converter.kp"\nvalues = [1.0]', "'grid' or 'sobol'"),
    ('[clearing]\nt_max = -1\n[[vary]]\nfield = "converter.kp"\nvalues = [0.01]', "t_max must be positive"),
    ('[clearing]\nt_max = 0.1\nresolution = 0.2\n[[vary]]\nfield = "converter.kp"\nvalues = [0.01]',
     "resolution (0.2 s) must not exceed t_max"),
    ('case = "nowhere.toml"\n[[vary]]\nfield = "converter.kp"\nvalues = [0.01]', "'nowhere.toml': no such file"),
    ('[[vary]]\nfield = "converter.kp"\nvalues = [0.01]\n[[vary]]\nfield = "converter.kp"\nvalues = [0.02]',
     "a field varies twice (converter.kp)"),
    ('[[vary]]\nfield = "converter.kp"\nfrom = 0.01\nto = 0.05\nn = 1000\n[[vary]]\nfield = "converter.ki"\n'
     'from = 1\nto = 2\nn = 1000', f"more than {MAX_STUDY_POINTS:,}"),
    ('[clearing]\nt_max = 20\n[[vary]]\nfield = "converter.kp"\nfrom = 0.01\nto = 0.05\nn = 300\n[[vary]]\n'
     'field = "converter.ki"\nfrom = 1\nto = 2\nn = 300', "GiB"),
    ('[[vary]]\nfield = "converter.kp"\nvalues = [0.01', "is not valid TOML"),
    ('[stable_share]\n[[vary]]\nfield = "converter.kp"\nvalues = [0.01]', "stable_share.n must be a positive integer"),
    ('[design]\nseed = 1.5\n[[vary]]\nfield = "converter.kp"\nvalues = [0.01]', "design.seed must be a non-negative"),
    ('[clearing]\nhorizon = 0.2\n[[vary]]\nfield = "converter.kp"\nvalues = [0.01]',
     "point 0 (converter.kp = 0.01): its post-fault inputs become constant 0.5 s after clearing"),
    ('[ride_through]\nretained_voltage = 0.1\n[[vary]]\nfield = "converter.kp"\nvalues = [0.01]',
     "[ride_through]: missing 1 required positional argument: 'duration'"),
    ('[ride_through]\nretained_voltage = 1.5\nduration = 0.1\n[[vary]]\nfield = "converter.kp"\nvalues = [0.01]',
     "[ride_through]: retained_voltage must be a number in [0, 1)"),
    ('[ride_through]\nduration = 0.1\nretained_voltage = 0\nramp = 2\n[[vary]]\nfield = "converter.kp"\n'
     'values = [0.01]', "[ride_through]: unknown key 'ramp'"),
    ('[stable_share]\nn = 0\n[[vary]]\nfield = "converter.kp"\nvalues = [0.01]', "stable_share.n must be a positive"),
    ('[stable_share]\nn = 10\nkind = "x"\n[[vary]]\nfield = "converter.kp"\nvalues = [0.01]',
     "stable_share.kind must be one of ('tlroa', 'roa')"),
])
def test_bad_studies_are_one_line(tmp_path, text, msg):
    p = _write(tmp_path, text)
    with pytest.raises(StudyError) as info:
        s = load_study(p)
        s.cases()
        if "horizon" in text:  # found where each point's plant is built
            study(s)
    assert msg in str(info.value) and "\n" not in str(info.value)
    rc, _, err = run_main(["study", p, "--out", tmp_path / "out"])
    assert_one_line_error(rc, err, msg)


def test_roa_study_writes_the_table_and_chart(tmp_path):
    p = _write(tmp_path, """
name = "one"
[clearing]
t_max = 0.5
resolution = 0.25
[[vary]]
field = "converter.STATCOM.kp"
values = [0.025]
[ride_through]
retained_voltage = 0.0
duration = 0.5
""")
    rc, out, err = run_main(["study", p, "--out", tmp_path / "out"])
    assert rc == 0, err
    assert "study one: 1 points" in out and "stable up to t_max: 1 points" in out
    rows = list(csv.reader((tmp_path / "out" / "study.csv").open()))
    assert rows[1][rows[0].index("stable_up_to_t_max")] == "True"
    assert (tmp_path / "out" / "cct.png").stat().st_size > 0 and (tmp_path / "out" / "study.txt").exists()
    assert (tmp_path / "out" / "study.parquet").stat().st_size > 0
    margin = float(rows[1][rows[0].index("ride_through_margin [-]")])
    assert rows[1][rows[0].index("rides_through")] == "True" and margin * 0.5 == pytest.approx(SEED_CCT, abs=1e-4)
    assert math.isclose(float(rows[1][0]), 0.025)
    assert any((tmp_path / "out" / "passes" / "ride-through").glob("family0000-pass*.npz"))  # its scan's passes


def test_csv_reads_back_with_its_dtypes_and_infinite_margins(tmp_path):
    """Float columns stay floats whatever their values (902 ms is written 902.0), NaN is an empty cell and a margin
    beyond max_scale is inf, not empty as a point that was not simulated; pyarrow infers as pandas does."""
    import pyarrow.csv as pc

    from solvers.studies import StudyTable

    s = study_from_dict({"vary": [{"field": "converter.ki", "values": [1.0, 2.0, 3.0]}]})
    cols = {"converter.ki": np.array([1.0, 2.0, 3.0]), "status": np.array(["ok", "ok", "no equilibrium"], object),
            "cct": np.array([902.0, 638.0, np.nan]), "n_windows": np.array([1, 1, 0]),
            "rides_through": np.array([True, True, None], object), "ride_through_margin": np.array([np.inf, 3.8, np.nan])}
    table = StudyTable(s, cols, {"converter.ki": "rad/(V s^2)", "cct": "ms", "ride_through_margin": "-"},
                       [None] * 3, [""] * 3)
    p = table.to_csv(tmp_path / "t.csv")
    rows = list(csv.reader(p.open()))
    assert rows[1] == ["1.0", "ok", "902.0", "1", "True", "inf"] and rows[3][2] == rows[3][5] == ""
    back = pc.read_csv(p)
    assert {f.name: str(f.type) for f in back.schema} == {
        "converter.ki [rad/(V s^2)]": "double", "status": "string", "cct [ms]": "double", "n_windows": "int64",
        "rides_through": "bool", "ride_through_margin [-]": "double"}
    assert back.column("ride_through_margin [-]").to_pylist() == [math.inf, 3.8, None]


def test_roa_study_refuses_an_out_in_use(tmp_path):
    """A second run on an --out in use (its OUT/.lock held, as roa train's is) is refused before it simulates."""
    from sampling.locks import ExclusiveLock

    p = _write(tmp_path, '[[vary]]\nfield = "converter.kp"\nvalues = [0.02]\n')
    (tmp_path / "out").mkdir()
    with ExclusiveLock(tmp_path / "out" / ".lock", ValueError):
        rc, _, err = run_main(["study", p, "--out", tmp_path / "out"])
    assert_one_line_error(rc, err, f"--out {tmp_path / 'out'} is in use by another training run or study (pid ", "choose another --out")
    assert not (tmp_path / "out" / "passes").exists()
