"""Basin problems as Python files: the shipped cases load, bad files are named."""

import math
from pathlib import Path

import numpy as np
import pytest

import solvers

CASES = Path(__file__).parents[3] / "cases" / "basins"


@pytest.mark.parametrize("name, dim, templates", [("duffing", 2, 5), ("lorenz", 3, 3), ("pendulum", 2, 2),
                                                    ("friction", 2, 2)])
def test_the_shipped_problems_load(name, dim, templates):
    p = solvers.load_problem(CASES / f"{name}.py")
    assert p.system.dim == dim and len(p.known) == templates and p.system.equilibrium is None
    assert 0 <= p.transient < p.horizon
    z = p.sample(50, seed=3)
    assert z.shape == (50, dim) and (z >= p.sample_lower).all() and (z <= p.sample_upper).all()
    assert np.array_equal(z, p.sample(50, seed=3))


def test_the_lorenz_problem_samples_its_flat_box_and_has_a_study():
    p = solvers.load_problem(CASES / "lorenz.py")
    assert (p.sample(20)[:, 2] == 0).all() and p.parameter == "sigma" and len(p.values) == 25
    assert p.values[0] == pytest.approx(0.12) and p.values[-1] == pytest.approx(0.18)
    assert p.system_at(0.15).name == "Lorenz, sigma = 0.15"


def test_the_pendulum_problem_declares_its_angle_periodic():
    p = solvers.load_problem(CASES / "pendulum.py")
    assert p.system.periodic == {0: pytest.approx(2 * math.pi)}


def _write(tmp_path, text):
    f = tmp_path / "problem.py"
    f.write_text(text)
    return f


@pytest.mark.parametrize("text, match", [
    ("horizon, transient = 10.0, 5.0\n", "define system .*or f\\(t, z\\) with lower and upper"),
    ("import torch\ndef f(t, z):\n    return -z\nlower, upper = [0.0], [1.0]\ntransient = 1.0\n",
     r"horizon \[s\] must be a number"),
    ("import torch\ndef f(t, z):\n    return -z\nlower, upper = [0.0], [1.0]\nhorizon, transient = 2.0, 1.0\n"
     "known = {'a': [0.1, 0.2]}\n", r"known\['a'\] must be 1 finite numbers"),
    ("import torch\ndef f(t, z):\n    return -z\nlower, upper = [0.0], [1.0]\nhorizon, transient = 2.0, 1.0\n"
     "sample_lower, sample_upper = [0.5], [0.2]\n", "sample_upper must be >= sample_lower"),
    ("import torch\ndef f(t, z):\n    return -z\nlower, upper = [0.0], [1.0]\nhorizon, transient = 2.0, 1.0\n"
     "def system_at(v):\n    return None\n", "a study needs system_at"),
    ("system = 3\nhorizon, transient = 2.0, 1.0\n", "system must be an ODESystem"),
    ("import torch\ndef f(t, z):\n    return -z\nlower, upper = [0.0], [1.0]\nhorizon, transient = 2.0, 1.0\n"
     "known = {'a': 'left'}\n", r"known\['a'\] must be 1 finite numbers"),
])
def test_a_bad_problem_file_is_named(tmp_path, text, match):
    with pytest.raises(ValueError, match=match):
        solvers.load_problem(_write(tmp_path, text))


def test_a_missing_problem_file_is_an_os_error(tmp_path):
    with pytest.raises(OSError, match="no such problem file"):
        solvers.load_problem(tmp_path / "absent.py")


def test_a_problem_from_f_labels_its_points(tmp_path):
    text = ("import torch\ndef f(t, z):\n    return z - z ** 3\nlower, upper = [-2.0], [2.0]\n"
            "horizon, transient = 20.0, 10.0\nknown = {'left': [-0.5], 'right': [0.5]}\n")
    p = solvers.load_problem(_write(tmp_path, text))
    lab = p.labels([[-1.5], [-0.2], [0.3], [1.7]])
    assert list(lab.names) == ["left", "left", "right", "right"]
    assert solvers.basin_stability(lab).share("left") == 0.5
