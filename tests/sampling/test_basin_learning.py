"""Active learning of basins: names that hold from batch to batch, acquisition at the borders, scores."""

import numpy as np
import pytest
import torch

import solvers
from sampling.basin_learning import UNDECIDED, BasinLabeller, learn_basins
from solvers.region.problems import BasinProblem


def two_wells_and_cycles() -> solvers.ODESystem:
    """x' = x - x^3 beside r' = -r (r - 1)(r - 2), theta' = 1: rest points and orbits at x = +-1, split by
    x = 0 and r = 1 (the system of the attractor tests)."""

    def f(t, z):
        x, y, w = z.unbind(1)
        r = torch.sqrt(y * y + w * w)
        g = -(r - 1.0) * (r - 2.0)
        return torch.stack([x - x ** 3, g * y - w, g * w + y], 1)

    return solvers.ODESystem(f, 3, None, [-2.0, -3.0, -3.0], [2.0, 3.0, 3.0], name="two wells and cycles")


def closed_form(z) -> np.ndarray:
    return (z[:, 0] > 0).astype(int) + 2 * (np.hypot(z[:, 1], z[:, 2]) > 1.0)


@pytest.fixture(scope="module")
def problem():
    s = two_wells_and_cycles()
    return BasinProblem(system=s, known={}, horizon=40.0, transient=20.0, sample_lower=s.lower,
                        sample_upper=s.upper, options={"samples": 200})


def _consistent(names, truth) -> bool:
    """Each name is one closed-form basin, and each basin one name."""
    pairs = set(zip(names, truth))
    return len(pairs) == len({n for n, _ in pairs}) == len({t for _, t in pairs})


def test_found_attractors_keep_their_names_from_call_to_call(problem):
    lab = BasinLabeller(problem)
    rng = np.random.default_rng(0)
    z1, z2 = rng.uniform(problem.system.lower, problem.system.upper, (2, 150, 3))
    n1, n2 = lab(z1), lab(z2)
    assert sorted(lab.classes) == [f"attractor {k}" for k in (1, 2, 3, 4)]
    assert set(lab.known) == set(lab.classes)  # each found one became a template
    assert _consistent(np.concatenate([n1, n2]), np.concatenate([closed_form(z1), closed_form(z2)]))
    assert sorted(kind for kind, _ in lab.attractors.values()) == ["equilibrium"] * 2 + ["periodic orbit"] * 2
    assert lab.calls == 2 and lab.runs == 300 and UNDECIDED not in n2


def test_active_learning_spends_its_budget_at_the_borders_and_scores_on_fresh_points(problem):
    got = learn_basins(problem, budget=160, initial=40, batch=40, validation=80, test=200, seed=1,
                       model_params={"epochs": 150})
    assert len(got.z) == 160 and len(got.rounds) == 4
    assert [r["labels"] for r in got.rounds] == [40, 80, 120, 160]
    assert _consistent(got.labels, closed_form(got.z))
    # the acquired points lie nearer the borders (x = 0, r = 1) than the uniform first ones
    def border(z):
        return np.minimum(np.abs(z[:, 0]), np.abs(np.hypot(z[:, 1], z[:, 2]) - 1.0))
    assert np.median(border(got.z[40:])) < 0.6 * np.median(border(got.z[:40]))
    t = got.test
    assert t["n"] == 200 and t["undecided"] == 0
    assert t["accuracy"] > 0.85 and t["verified_accuracy"] >= max(t["accuracy"], 0.97)
    assert 0 < t["sent"] < 1 and t["solver_runs"] == round(t["sent"] * t["n"])
    s = got.summary()
    assert s["labels_used"] == 160 and s["solver_runs"] == 160 + 80 + 200 + t["solver_runs"]
    assert got.model.metadata_["test"] == t


def test_bad_budgets_are_named(problem):
    with pytest.raises(ValueError, match="budget must be a whole number >= 20"):
        learn_basins(problem, budget=5)
    with pytest.raises(ValueError, match="initial must lie in 2..budget"):
        learn_basins(problem, budget=50, initial=60)


def test_surrogate_parameters_that_are_not_the_models_are_named(problem):
    with pytest.raises(ValueError, match=r"surrogate parameters \['widths'\] are not BasinSurrogate's"):
        learn_basins(problem, budget=40, model_params={"widths": 3})
    with pytest.raises(ValueError, match=r"\['classes'\]"):
        learn_basins(problem, budget=40, model_params={"classes": ["a", "b"]})


class _Killed(Exception):
    pass


def test_a_killed_run_resumes_from_its_checkpoints_to_the_same_model_and_labels(problem, tmp_path):
    """The run is stopped in its second round, before that round's checkpoint, and started again: it reads the
    first round's checkpoint instead of labelling anew, makes the second round's labels again, and ends where the
    run never stopped ends (labels, names, weights, test scores)."""
    kw = dict(budget=100, initial=40, batch=20, validation=60, test=80, seed=3, model_params={"epochs": 60})
    whole = learn_basins(problem, **kw)

    def kill(message):
        if message.startswith("round 2:"):
            raise _Killed

    with pytest.raises(_Killed):
        learn_basins(problem, checkpoints=tmp_path, progress=kill, **kw)
    said = []
    resumed = learn_basins(problem, checkpoints=tmp_path, progress=said.append, **kw)
    assert said[0].startswith("resumed after round 1: 40 labels")
    assert len(said) == 1 + 3  # the three rounds left, not the first again
    assert np.array_equal(resumed.z, whole.z) and list(resumed.labels) == list(whole.labels)
    assert resumed.model.classes_ == whole.model.classes_
    for a, b in zip(resumed.model.members_.parameters(), whole.model.members_.parameters()):
        assert torch.equal(a, b)
    assert resumed.test == whole.test
    assert resumed.model.verify_confidence_ == whole.model.verify_confidence_
    assert [r["labels"] for r in resumed.rounds] == [r["labels"] for r in whole.rounds] == [40, 60, 80, 100]
    # the labeller counts the runs checkpointed and its own: the killed round's 20 are not counted twice
    assert resumed.labeller.runs == whole.labeller.runs
    assert resumed.model.metadata_["templates"] == whole.model.metadata_["templates"]


def test_checkpoints_of_other_settings_are_refused(problem, tmp_path):
    kw = dict(budget=60, initial=40, batch=20, validation=60, test=20, model_params={"epochs": 20})
    learn_basins(problem, checkpoints=tmp_path, seed=1, **kw)
    with pytest.raises(ValueError, match=r"checkpoints in .* are of a run with other seed \(1 there, 2 here\)"):
        learn_basins(problem, checkpoints=tmp_path, seed=2, **kw)
    other = BasinProblem(system=problem.system, known={}, horizon=30.0, transient=20.0,
                         sample_lower=problem.sample_lower, sample_upper=problem.sample_upper,
                         options=problem.options)
    with pytest.raises(ValueError, match=r"other labels"):
        learn_basins(other, checkpoints=tmp_path, seed=1, **kw)
