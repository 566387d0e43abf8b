"""Attractor labels and basin stability: closed-form basins, a forced linear oscillator, pybasin's cases."""

import json
import math
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import torch

import solvers
from solvers.ode.status import Status

REFERENCES = Path(__file__).parent / "data" / "attractor_references.json"


def two_wells_and_cycles(a: float = 1.0) -> solvers.ODESystem:
    """x' = x - x^3 beside a planar flow r' = -r (r - a)(r - 2), theta' = 1: four attractors, (+-1, origin)
    (equilibria) and (+-1, the circle r = 2) (orbits of period 2 pi); basins split by x = 0 and r = a."""

    def f(t, z):
        x, y, w = z.unbind(1)
        r = torch.sqrt(y * y + w * w)
        g = -(r - a) * (r - 2.0)
        return torch.stack([x - x ** 3, g * y - w, g * w + y], 1)

    return solvers.ODESystem(f, 3, None, [-2.0, -3.0, -3.0], [2.0, 3.0, 3.0], name="two wells and cycles")


def closed_form(z, a: float = 1.0) -> np.ndarray:
    """0: (-1, rest), 1: (+1, rest), 2: (-1, cycle), 3: (+1, cycle)."""
    return (z[:, 0] > 0).astype(int) + 2 * (np.hypot(z[:, 1], z[:, 2]) > a)


@pytest.fixture(scope="module")
def wells():
    system = two_wells_and_cycles()
    rng = np.random.default_rng(3)
    z = rng.uniform(system.lower, system.upper, (300, 3))
    away = (np.abs(z[:, 0]) > 0.05) & (np.abs(np.hypot(z[:, 1], z[:, 2]) - 1.0) > 0.05)
    return system, z[away]


def test_found_attractors_are_the_closed_form_ones_with_their_basins(wells):
    system, z = wells
    lab = solvers.attractor_labels(system, z, horizon=40.0, transient=20.0, samples=200)
    assert len(lab.attractors) == 4 and all(a.found for a in lab.attractors)
    kinds = sorted(a.kind for a in lab.attractors)
    assert kinds == ["equilibrium", "equilibrium", "periodic orbit", "periodic orbit"]
    truth = closed_form(z)
    for a_idx, a in enumerate(lab.attractors):
        members = lab.attractor == a_idx
        classes = np.unique(truth[members])
        assert len(classes) == 1  # each found attractor is one closed-form basin, wholly
        c = int(classes[0])
        x_end = 1.0 if c % 2 else -1.0
        if a.kind == "equilibrium":
            assert c < 2 and np.allclose(a.point, [x_end, 0.0, 0.0], atol=1e-6)
        else:
            assert c >= 2 and a.period == pytest.approx(2 * math.pi, rel=1e-3)
            assert a.point[0] == pytest.approx(x_end, abs=1e-6)
            assert np.hypot(a.point[1], a.point[2]) == pytest.approx(2.0, abs=1e-4)
    assert (lab.status == int(Status.FINISHED)).all()
    table = solvers.basin_stability(lab)
    assert table.columns["share"].sum() == pytest.approx(1.0)
    for k in range(4):
        p = (truth == k).mean()
        name = lab.attractors[int(np.unique(lab.attractor[truth == k])[0])].name
        assert table.share(name) == pytest.approx(p)
        assert table.standard_error(name) == pytest.approx(math.sqrt(p * (1 - p) / len(z)))


def test_templates_name_the_attractors_and_give_the_same_labels(wells):
    system, z = wells
    known = {"left rest": [-0.5, 0.1, 0.1], "right rest": [0.5, 0.2, -0.1], "left cycle": [-0.5, 1.5, 0.0],
             "right cycle": [0.5, 0.0, 2.5]}
    lab = solvers.attractor_labels(system, z, horizon=40.0, transient=20.0, samples=200, known=known)
    assert [a.name for a in lab.attractors] == list(known) and not any(a.found for a in lab.attractors)
    assert (lab.attractor == closed_form(z)).all()
    assert set(lab.names) == set(known) and lab.share.min() >= 0.5
    # batches of a few rows on an executor: every batch runs the templates, the labels are the same
    with ThreadPoolExecutor(2) as ex:
        again = solvers.attractor_labels(system, z, horizon=40.0, transient=20.0, samples=200, known=known,
                                         executor=ex, batch_size=37)
    assert (again.attractor == lab.attractor).all()


def test_two_templates_that_reach_one_attractor_are_one(wells):
    system, _ = wells
    with pytest.warns(solvers.region.attractors.TemplateWarning, match="'a' and 'b' reach the same attractor"):
        lab = solvers.attractor_labels(system, [[0.5, 0.1, 0.0], [0.4, 0.0, 0.2]], horizon=40.0, transient=20.0,
                                       samples=200, known={"a": [0.5, 0.1, 0.1], "b": [0.7, -0.2, 0.1]})
    assert [a.same_as for a in lab.attractors] == [None, "a"] and list(lab.names) == ["a", "a"]
    assert lab.counts() == {"a": 2, "b": 0} and "no runs of its own" in lab.attractors[1].describe()


def forced_oscillator(zeta=0.1, omega=1.3, amplitude=0.5) -> solvers.ODESystem:
    def f(t, z):
        return torch.stack([z[:, 1], -2 * zeta * z[:, 1] - z[:, 0] + amplitude * torch.cos(omega * t)], 1)

    return solvers.ODESystem(f, 2, None, [-2.0, -2.0], [2.0, 2.0], name="forced linear oscillator",
                             forcing_period=2 * math.pi / omega)


def test_a_forced_linear_oscillator_has_one_periodic_attractor_of_the_known_amplitude():
    zeta, omega, amplitude = 0.1, 1.3, 0.5
    system = forced_oscillator(zeta, omega, amplitude)
    z = np.random.default_rng(0).uniform(system.lower, system.upper, (40, 2))
    lab = solvers.attractor_labels(system, z, horizon=300.0, transient=200.0, phases=16, rtol=1e-10, atol=1e-10)
    (a,) = lab.attractors
    assert a.kind == "periodic orbit" and a.period == pytest.approx(2 * math.pi / omega, rel=1e-12)
    gain = amplitude / math.hypot(1 - omega ** 2, 2 * zeta * omega)
    phi = math.atan2(2 * zeta * omega, 1 - omega ** 2)
    # x(t) = gain cos(omega t - phi): at the forcing's phase 0, (gain cos phi, gain omega sin phi)
    assert a.point == pytest.approx([gain * math.cos(phi), gain * omega * math.sin(phi)], abs=1e-7)
    assert (a.upper[0] - a.lower[0]) / 2 == pytest.approx(gain, rel=2e-2)  # 16 samples a period
    assert (lab.attractor == 0).all() and solvers.basin_stability(lab).share(a.name) == 1.0


def test_a_declared_forcing_period_is_checked_against_f():
    def f(t, z):
        return torch.stack([z[:, 1], -z[:, 0] + torch.cos(1.3 * t)], 1)

    with pytest.raises(ValueError, match="forcing_period = 6.28319 s is not a period of f"):
        solvers.ODESystem(f, 2, None, [-1, -1], [1, 1], forcing_period=2 * math.pi)
    with pytest.raises(ValueError, match="forcing_period"):
        solvers.ODESystem(f, 2, None, [-1, -1], [1, 1], forcing_period=-1.0)


def test_a_system_without_an_equilibrium_refuses_settle_labels_by_name():
    system = forced_oscillator()
    assert system.equilibrium is None and system.describe()["forcing_period"] == pytest.approx(2 * math.pi / 1.3)
    with pytest.raises(ValueError, match="has no equilibrium .*the Lyapunov initial region needs one"):
        solvers.label(system, [[0.1, 0.2]], kind="roa")
    with pytest.raises(ValueError, match="has no equilibrium"):
        system.jacobian()


@pytest.mark.parametrize("bad, match", [
    ({"transient": 50.0}, "transient must lie in"),
    ({"match": 0.0}, "match must be a share"),
    ({"match": True}, "match must be a number"),
    ({"samples": 0}, "samples"),
    ({"known": {"a": [0.1]}}, r"known\['a'\]"),
    ({"method": "rk4"}, "method must be an embedded pair"),
])
def test_bad_arguments_are_named(bad, match):
    options = {"horizon": 50.0, "transient": 20.0, **bad}
    with pytest.raises(ValueError, match=match):
        solvers.attractor_labels(forced_oscillator(), [[0.1, 0.2]], **options)


def test_a_tail_shorter_than_a_forcing_period_is_refused():
    with pytest.raises(ValueError, match="holds no whole period of the forcing"):
        solvers.attractor_labels(forced_oscillator(), [[0.1, 0.2]], horizon=22.0, transient=20.0)


def test_a_numerical_end_is_undecided_not_an_attractor():
    system = forced_oscillator()
    lab = solvers.attractor_labels(system, [[0.1, 0.2], [1.0, -1.0]], horizon=300.0, transient=200.0,
                                   max_steps=50)
    assert (lab.attractor == -1).all() and list(lab.names) == ["undecided", "undecided"]
    assert lab.counts() == {"undecided": 2} and (lab.status == int(Status.MAX_STEPS)).all()
    assert solvers.basin_stability(lab).share("undecided") == 1.0


def test_a_basin_stability_study_gives_the_closed_form_curves():
    def planar(a):
        def f(t, z):
            r = torch.sqrt(z[:, 0] ** 2 + z[:, 1] ** 2)
            g = -(r - a) * (r - 2.0)
            return torch.stack([g * z[:, 0] - z[:, 1], g * z[:, 1] + z[:, 0]], 1)

        return solvers.ODESystem(f, 2, None, [-3.0, -3.0], [3.0, 3.0], name=f"cycle at 2, a = {a}")

    z = np.random.default_rng(5).uniform(-3.0, 3.0, (200, 2))
    values = [0.5, 1.0, 1.5]
    r = np.hypot(z[:, 0], z[:, 1])
    z = z[np.min(np.abs(r[:, None] - np.array(values)), axis=1) > 0.05]
    r = np.hypot(z[:, 0], z[:, 1])
    study = solvers.basin_stability_study(planar, values, z, parameter="a", horizon=40.0, transient=20.0,
                                          samples=200, known={"rest": [0.1, 0.0], "cycle": [2.5, 0.0]})
    assert list(study.columns["a"]) == values
    for k, a in enumerate(values):
        assert study.shares("cycle")[k] == pytest.approx((r > a).mean())
        assert study.shares("rest")[k] == pytest.approx((r < a).mean())
    table = study.to_pandas() if _has_pandas() else None
    if table is not None:
        assert list(table["a"]) == values


def _has_pandas() -> bool:
    try:
        import pandas  # noqa: F401
    except ImportError:
        return False
    return True


def test_the_tables_write_csv_that_reads_back(wells, tmp_path):
    system, z = wells
    lab = solvers.attractor_labels(system, z[:40], horizon=40.0, transient=20.0, samples=200)
    path = solvers.basin_stability(lab).to_csv(tmp_path / "basins.csv")
    rows = path.read_text().splitlines()
    assert rows[0] == "attractor,kind,period [s],count,share,standard_error"
    assert len(rows) == 1 + len(lab.attractors)


CASES = Path(__file__).parents[3] / "cases" / "basins"


def test_duffing_labels_equal_an_independent_reference():
    ref = json.loads(REFERENCES.read_text())["duffing"]
    z = np.array(ref["z"])
    problem = solvers.load_problem(CASES / "duffing.py")
    lab = problem.labels(z)
    assert list(lab.names) == ref["labels"]
    periods = {a.name: round(a.period / (2 * math.pi)) for a in lab.attractors}
    assert periods == {"y1": 1, "y2": 1, "y3": 2, "y4": 2, "y5": 3}
    # the early stop changes no label: every run to the horizon gives the same
    full = problem.labels(z[:20], early_stop=False)
    assert list(full.names) == ref["labels"][:20]


def test_duffing_attractors_are_found_without_templates():
    ref = json.loads(REFERENCES.read_text())["duffing"]
    problem = solvers.load_problem(CASES / "duffing.py")
    lab = problem.labels(np.array(ref["z"]), known={}, horizon=400.0, transient=300.0)
    truth = np.array(ref["labels"])
    assert len(lab.attractors) == len(set(ref["labels"]))
    for k in range(len(lab.attractors)):  # each found attractor is one reference class, wholly
        assert len(set(truth[lab.attractor == k])) == 1


def test_lorenz_labels_equal_an_independent_reference():
    ref = json.loads(REFERENCES.read_text())["lorenz"]
    lab = solvers.load_problem(CASES / "lorenz.py").labels(np.array(ref["z"]))
    assert list(lab.names) == ref["labels"]
    assert [a.kind for a in lab.attractors] == ["bounded aperiodic", "bounded aperiodic", "unbounded"]


def test_a_template_named_unbounded_that_stays_bounded_keeps_the_name_for_the_runs_that_escape():
    def f(t, z):
        return -z + z ** 3

    system = solvers.ODESystem(f, 1, None, [-3.0], [3.0], name="cubic")
    with pytest.warns(solvers.region.attractors.TemplateWarning, match="'rest' and 'unbounded'"):
        lab = solvers.attractor_labels(system, [[0.2], [-0.4], [2.0], [-1.5]], horizon=20.0, transient=10.0,
                                       known={"rest": [0.1], "unbounded": [0.5]})
    assert [a.name for a in lab.attractors] == ["rest", "unbounded"]
    assert [a.kind for a in lab.attractors] == ["equilibrium", "unbounded"]
    assert list(lab.names) == ["rest", "rest", "unbounded", "unbounded"]
    assert lab.counts() == {"rest": 2, "unbounded": 2}


def test_pendulum_attractors_equal_the_settle_labels_modulo_the_period():
    """Two mechanisms, one answer: a state reaches the resting attractor exactly where its run settles at the
    equilibrium modulo 2 pi (the Lyapunov region and its periodic copies), the rotating orbit elsewhere."""
    problem = solvers.load_problem(CASES / "pendulum.py")
    z = problem.sample(60, seed=11)
    lab = problem.labels(z)
    assert [a.kind for a in lab.attractors] == ["equilibrium", "periodic orbit"]
    theta = math.asin(0.5)

    def f(t, x):  # the file's pendulum, posed around its rest point
        return torch.stack([x[:, 1], -0.1 * x[:, 1] + 0.5 - torch.sin(x[:, 0])], 1)

    settle = solvers.ODESystem(f, 2, [theta, 0.0], problem.system.lower, problem.system.upper,
                               periodic={0: 2 * math.pi})
    settled = solvers.label(settle, z, kind="roa", horizon=problem.horizon, modulo_period=True, orbit_exit=True,
                            rtol=1e-8, atol=1e-6)
    assert 0 < settled.sum() < len(z)
    assert list(lab.names) == ["FP" if s else "LC" for s in settled]


def test_basin_stability_of_names_equals_that_of_the_labels(wells):
    system, z = wells
    lab = solvers.attractor_labels(system, z, horizon=40.0, transient=20.0, samples=200)
    kinds = {a.name: (a.kind, a.period) for a in lab.attractors}
    names = lab.names.copy()
    names[:3] = "undecided"
    a = solvers.basin_stability(names, kinds)
    lab.attractor[:3] = -1
    b = solvers.basin_stability(lab)
    for col in a.columns:
        assert np.array_equal(a.columns[col], b.columns[col], equal_nan=col == "period"), col
    c = solvers.basin_stability(np.array(["x", "y", "x", "undecided"]))  # names alone: kinds unknown
    assert list(c.columns["attractor"]) == ["x", "y", "undecided"] and list(c.columns["kind"]) == ["-", "-", "undecided"]
    assert c.share("x") == 0.5


def test_dop853_gives_the_closed_form_basins_too(wells):
    system, z = wells
    lab = solvers.attractor_labels(system, z, horizon=40.0, transient=20.0, samples=200, method="dop853")
    five = solvers.attractor_labels(system, z, horizon=40.0, transient=20.0, samples=200)
    assert lab.settings["method"] == "dop853" and five.settings["method"] == "dopri5"
    assert np.array_equal(lab.names, five.names)
    assert sorted(a.kind for a in lab.attractors) == ["equilibrium", "equilibrium", "periodic orbit", "periodic orbit"]


def test_a_plant_is_refused_by_name_not_crashed_on_or_misread():
    """A plant's windows would restart from w at wmax (not a state) and name each runaway converter's rest at
    wmax a bounded set of its own: attractor_labels refuses it up front and names the labels that answer."""
    plant = solvers.PlantSystem(solvers.resolve_case("seed"))
    with pytest.raises(ValueError, match=r"'seed' maps its integration state .*solvers.label_details"):
        solvers.attractor_labels(plant, plant.lower[None], horizon=10.0, transient=8.0)
