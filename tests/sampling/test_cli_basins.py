"""``roa basins``: a problem file's attractors, basin stability and study, written as tables and pictures."""

import csv

import numpy as np
import pytest
from roa_cli import assert_one_line_error, run_main

BISTABLE = """
import torch

def f(t, z):
    x, y = z[:, 0], z[:, 1]
    return torch.stack([x - x ** 3, -y], 1)

lower, upper = [-2.0, -1.0], [2.0, 1.0]
names = ["x", "y"]
horizon, transient = 20.0, 10.0
known = {"left": [-0.5, 0.0], "right": [0.5, 0.0]}
"""

STUDY = BISTABLE + """
from solvers import ODESystem

def system_at(a):
    def g(t, z):
        x, y = z[:, 0], z[:, 1]
        return torch.stack([(x - a) - (x - a) ** 3, -y], 1)
    return ODESystem(g, 2, None, lower, upper, names=names, name=f"shifted by {a}")

parameter, values = "a", [-0.5, 0.0, 0.5]
known = {"left": [-1.9, 0.0], "right": [1.9, 0.0]}   # inside the basins at every a
"""


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture
def problem(tmp_path):
    p = tmp_path / "bistable.py"
    p.write_text(BISTABLE)
    return p


def test_roa_basins_writes_the_shares_the_attractors_and_the_labels(problem, tmp_path):
    out = tmp_path / "out"
    rc, stdout, err = run_main(["basins", problem, "--points", 200, "--seed", 1, "--out", out])
    assert rc == 0, err
    basins = {r["attractor"]: r for r in _rows(out / "basins.csv")}
    labels = _rows(out / "labels.csv")
    assert set(basins) == {"left", "right"} and len(labels) == 200
    x = np.array([float(r["x"]) for r in labels])
    assert [r["attractor"] for r in labels] == ["right" if v > 0 else "left" for v in x]
    p = (x < 0).mean()
    assert float(basins["left"]["share"]) == pytest.approx(p)
    assert float(basins["left"]["standard_error"]) == pytest.approx(np.sqrt(p * (1 - p) / 200))
    kinds = {r["attractor"]: r["kind"] for r in _rows(out / "attractors.csv")}
    assert kinds == {"left": "equilibrium", "right": "equilibrium"}
    assert (out / "basins.png").stat().st_size > 0 and (out / "basins.json").exists()
    assert "left" in stdout and "equilibrium" in stdout


def test_roa_basins_labels_given_points_and_runs_a_study(tmp_path):
    prob = tmp_path / "study.py"
    prob.write_text(STUDY)
    pts = tmp_path / "pts.npy"
    np.save(pts, np.array([[-1.5, 0.2], [-0.3, 0.0], [0.2, -0.5], [1.9, 0.9]]))
    out = tmp_path / "out"
    rc, _, err = run_main(["basins", prob, "--from", pts, "--study", "--out", out])
    assert rc == 0, err
    assert [r["attractor"] for r in _rows(out / "labels.csv")] == ["left", "left", "right", "right"]
    study = _rows(out / "study.csv")
    assert [float(r["a"]) for r in study] == [-0.5, 0.0, 0.5]
    # the basins' border moves with a: x = a
    assert [float(r["share left"]) for r in study] == [0.25, 0.5, 0.75]
    assert (out / "study.png").stat().st_size > 0


def test_roa_basins_bad_input_is_one_line(problem, tmp_path):
    rc, _, err = run_main(["basins", tmp_path / "absent.py", "--out", tmp_path / "o"])
    assert_one_line_error(rc, err, "no such problem file")
    rc, _, err = run_main(["basins", problem, "--points", 0, "--out", tmp_path / "o"])
    assert_one_line_error(rc, err, "--points")
    rc, _, err = run_main(["basins", problem, "--study", "--points", 5, "--out", tmp_path / "o"])
    assert_one_line_error(rc, err, "--study", "system_at")
    pts = tmp_path / "p.npy"
    np.save(pts, np.zeros((3, 3)))
    rc, _, err = run_main(["basins", problem, "--from", pts, "--out", tmp_path / "o"])
    assert_one_line_error(rc, err, "3 coordinates", "has 2")


def test_roa_basins_on_a_process_pool_gives_the_same_labels(problem, tmp_path):
    """The problem file's functions reach the worker processes (pickled by value) and label alike."""
    outs = []
    for spec in ("local", "processes=2"):
        out = tmp_path / spec.replace("=", "")
        rc, _, err = run_main(["basins", problem, "--points", 60, "--executor", spec, "--out", out])
        assert rc == 0, err
        outs.append([r["attractor"] for r in _rows(out / "labels.csv")])
    assert outs[0] == outs[1]


def test_roa_basins_learn_trains_a_surrogate_that_answers_for_the_points(problem, tmp_path):
    import json

    from surrogate.basin_model import BasinSurrogate

    out = tmp_path / "learned"
    rc, stdout, err = run_main(["basins", problem, "--learn", 80, "--points", 300, "--seed", 2, "--out", out])
    assert rc == 0, err
    for name in ("model.pt", "learning.json", "slice.png", "basins.csv", "labels.csv"):
        assert (out / name).is_file(), name
    labels = _rows(out / "labels.csv")
    x = np.array([float(r["x"]) for r in labels])
    right = np.array([r["attractor"] for r in labels]) == np.where(x > 0, "right", "left")
    assert len(labels) == 300 and right[np.abs(x) > 0.05].all() and right.mean() >= 0.99
    verified = np.array([r["verified"] == "True" for r in labels])
    top = np.array([float(r["top_probability"]) for r in labels])
    summary = json.loads((out / "learning.json").read_text())
    assert np.array_equal(verified, top < summary["verify_confidence"])
    assert summary["labels_used"] == 80 and summary["classes"] == ["left", "right"]
    assert summary["test"]["verified_accuracy"] == 1.0
    basins = {r["attractor"]: float(r["share"]) for r in _rows(out / "basins.csv")}
    assert basins["left"] == pytest.approx((x < 0).mean())
    model = BasinSurrogate.load(out / "model.pt")
    assert model.classes_ == ("left", "right")
    assert "test: accuracy" in stdout


def test_roa_basins_learn_started_again_resumes_from_its_checkpoints(problem, tmp_path):
    out = tmp_path / "learned"
    args = ["basins", problem, "--learn", 60, "--points", 100, "--seed", 5, "--out", out]
    rc, first, err = run_main(args)
    assert rc == 0, err
    assert (out / "checkpoints" / "state.json").is_file()
    labels = (out / "labels.csv").read_text()
    rc, again, err = run_main(args)  # every round is checkpointed: nothing is labelled for training again
    assert rc == 0, err
    assert "resumed after round" in again and "round 1:" not in again
    assert (out / "labels.csv").read_text() == labels
    rc, _, err = run_main(["basins", problem, "--learn", 80, "--points", 100, "--seed", 5, "--out", out])
    assert_one_line_error(rc, err, "--learn: the checkpoints in", "budget (60 there, 80 here)")


def test_roa_basins_learn_and_study_are_one_or_the_other(tmp_path):
    p = tmp_path / "study.py"
    p.write_text(STUDY)
    rc, _, err = run_main(["basins", p, "--learn", 50, "--study", "--out", tmp_path / "o"])
    assert_one_line_error(rc, err, "--study and --learn: choose one")


def test_a_trained_basin_model_answers_given_points_and_roa_query_points_to_it(problem, tmp_path):
    import json

    out = tmp_path / "learned"
    rc, _, err = run_main(["basins", problem, "--learn", 60, "--points", 50, "--out", out])
    assert rc == 0, err
    z = np.random.default_rng(4).uniform([-2, -1], [2, 1], (200, 2))
    z = z[np.abs(z[:, 0]) > 0.05][:120]  # off the border x = 0, where a model of 60 labels may still err
    np.save(tmp_path / "z.npy", z)
    rc, stdout, err = run_main(["basins", problem, "--model", out / "model.pt", "--from", tmp_path / "z.npy",
                                "--out", tmp_path / "answered"])
    assert rc == 0, err
    labels = _rows(tmp_path / "answered" / "labels.csv")
    assert [r["attractor"] for r in labels] == ["right" if v > 0 else "left" for v in z[:, 0]]
    answers = json.loads((tmp_path / "answered" / "answers.json").read_text())
    assert answers["points"] == 120 and answers["model"].endswith("model.pt")
    assert not (tmp_path / "answered" / "model.pt").exists()
    rc, _, err = run_main(["query", out / "model.pt", tmp_path / "z.npy"])
    assert_one_line_error(rc, err, "is a basin surrogate", "roa basins PROBLEM.py --model")
    other = tmp_path / "other.py"
    other.write_text(BISTABLE.replace("x - x ** 3", "2 * x - x ** 3"))
    rc, _, err = run_main(["basins", other, "--model", out / "model.pt", "--out", tmp_path / "o2"])
    assert_one_line_error(rc, err, "--model", "fingerprint")
    rc, _, err = run_main(["basins", problem, "--model", out / "model.pt", "--learn", 50, "--out", tmp_path / "o3"])
    assert_one_line_error(rc, err, "--learn and --model: choose one")
