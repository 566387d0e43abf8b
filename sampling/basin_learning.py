"""Active learning of basins: a surrogate of several classes, taught where it is unsure.

:func:`learn_basins` trains a :class:`~surrogate.basin_model.BasinSurrogate` for a basin problem
(:func:`solvers.load_problem`) from labels made by simulation (:func:`solvers.attractor_labels`):

1. a validation set and a test set, each drawn uniformly from the problem's sample box and
   labelled once (fresh draws: they share no point with the training labels);
2. ``initial`` uniform points, labelled, and a first fit;
3. rounds: a fresh pool of uniform candidates, scored by the ensemble's entropy (highest where the
   classes meet), of which ``batch`` are picked spread out (:func:`sampling.acquisition.select_diverse`),
   labelled and added; the ensemble is refitted (warm, unless a new attractor appeared), until
   ``budget`` training labels are spent;
4. the verification confidence is calibrated on the validation set, and the test set scores the
   model: accuracy, and verified answers (right, and the share sent to the solver).

With ``checkpoints``, every fit writes a round checkpoint (:class:`sampling.checkpoint.RoundStore`),
and a killed run started again with the same problem and settings resumes after the last one, to
the same labels and weights as a run never stopped.

Names stay the same from batch to batch (:class:`BasinLabeller`): an attractor found among the runs
of one batch becomes a template for the next (the first initial point that reached it), so that
every later batch names it alike.  Undecided runs (a numerical end) are no class: left out of
training and of the scores, and counted.
"""

from __future__ import annotations

import json
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from solvers.region.attractors import TemplateWarning
from surrogate.basin_model import BasinSurrogate
from surrogate.params import check_params

from .acquisition import select_diverse
from .checkpoint import RoundStore

__all__ = ["BasinLabeller", "BasinLearning", "learn_basins", "UNDECIDED"]

#: The label of a run that ended for a numerical reason.
UNDECIDED = "undecided"


def _point_lists(points: dict) -> dict:
    """``{name: point}`` with each point as a list of floats (JSON: templates, in checkpoints and model files)."""
    return {str(k): [float(x) for x in np.asarray(v).reshape(-1)] for k, v in points.items()}


class BasinLabeller:
    """Attractor names of points, the same names in every call: ``labeller(z) -> ndarray of str``.

    Parameters
    ----------
    problem : BasinProblem
        The system, its templates and settings.
    executor : optional
        Runs the integration batches (:mod:`sampling.executors`).
    known : mapping of str to array_like, optional
        More templates, after the problem's: those a trained model records
        (``model.metadata_["templates"]``), so that a new labeller names its attractors alike.

    Attributes
    ----------
    known : dict of str to ndarray
        The templates: the problem's, then one per attractor found so far.
    classes : list of str
        Every attractor named so far, in order of appearance (the problem's templates first).
    attractors : dict of str to (str, float)
        Each named attractor's kind and period [s] (:class:`solvers.region.kinds.Attractor`).
    calls, runs, seconds : int, int, float
        Calls made, points labelled, time spent [s].
    """

    def __init__(self, problem, executor=None, known=None) -> None:
        self.problem, self.executor = problem, executor
        self.known = {**problem.known, **{str(k): np.asarray(v, dtype=np.float64) for k, v in (known or {}).items()}}
        self.classes: list[str] = []
        self.attractors: dict[str, tuple[str, float]] = {}
        self.calls, self.runs, self.seconds = 0, 0, 0.0

    def __call__(self, z) -> np.ndarray:
        t0 = time.perf_counter()
        z = np.atleast_2d(np.asarray(z, dtype=np.float64))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TemplateWarning)  # a found attractor's template may reach a listed one
            lab = self.problem.labels(z, known=self.known, executor=self.executor)
        names = []
        for k, a in enumerate(lab.attractors):
            name = a.name
            if a.found:  # name it for good and make its first run a template of the calls to come
                name = self._fresh()
                self.known[name] = z[int(np.flatnonzero(lab.attractor == k)[0])]
            names.append(name)
            if (lab.attractor == k).any() and name not in self.classes:
                self.classes.append(name)
                self.attractors[name] = (a.kind, float(a.period))
        out = np.asarray([names[i] if i >= 0 else UNDECIDED for i in lab.attractor], dtype=object)
        self.calls, self.runs = self.calls + 1, self.runs + len(z)
        self.seconds += time.perf_counter() - t0
        return out

    def state(self) -> dict:
        """What the labeller has named so far, JSON-able (:meth:`restore` sets it back)."""
        return {"known": _point_lists(self.known), "classes": list(self.classes),
                "attractors": {k: [kind, float(period)] for k, (kind, period) in self.attractors.items()},
                "calls": self.calls, "runs": self.runs, "seconds": self.seconds}

    def restore(self, state: dict) -> None:
        """Name as a labeller whose :meth:`state` was ``state`` does."""
        self.known = {k: np.asarray(v, dtype=np.float64) for k, v in state["known"].items()}
        self.classes = list(state["classes"])
        self.attractors = {k: (str(kind), float(period)) for k, (kind, period) in state["attractors"].items()}
        self.calls, self.runs, self.seconds = int(state["calls"]), int(state["runs"]), float(state["seconds"])

    def _fresh(self) -> str:
        k = 1
        while f"attractor {k}" in self.known or f"attractor {k}" in self.classes:
            k += 1
        return f"attractor {k}"


@dataclass
class BasinLearning:
    """What :func:`learn_basins` made.

    Attributes
    ----------
    model : BasinSurrogate
        Fitted and calibrated.
    z, labels : ndarray
        The training points and their labels (undecided ones included, as labelled).
    rounds : list of dict
        Per round: labels used, validation accuracy, labelling and training seconds.
    test : dict
        The model on the test set: ``accuracy``, ``verified_accuracy``, ``sent`` (share verified),
        ``n`` and ``undecided``.
    labeller : BasinLabeller
    seconds : float
    """

    model: BasinSurrogate
    z: np.ndarray = field(repr=False)
    labels: np.ndarray = field(repr=False)
    rounds: list
    test: dict
    labeller: BasinLabeller = field(repr=False)
    seconds: float = 0.0

    def summary(self) -> dict:
        """JSON-able figures: classes, labels used, rounds, test scores, verification confidence."""
        return {"classes": list(self.model.classes_), "labels_used": int(len(self.z)),
                "solver_runs": int(self.labeller.runs), "rounds": self.rounds, "test": self.test,
                "verify_confidence": self.model.verify_confidence_, "seconds": round(self.seconds, 2)}


def learn_basins(problem, *, budget: int = 2000, initial: int | None = None, batch: int | None = None,
                 pool: int = 20, validation: int = 1000, test: int = 1000, max_error: float = 0.0005,
                 seed: int = 0, executor=None, model_params: dict | None = None,
                 checkpoints=None, progress=None) -> BasinLearning:
    """Train a basin surrogate for ``problem`` by active learning (module docstring).

    Parameters
    ----------
    problem : BasinProblem
    budget : int
        Training labels in all, ``>= 20``.
    initial : int, optional
        Uniform labels of the first fit (default a quarter of the budget, at least 10).
    batch : int, optional
        Labels per round (default an eighth of the rest, at least 1).
    pool : int
        Candidates per label of a round.
    validation, test : int
        Sizes of the validation set (early stopping, calibration) and of the test set.
    max_error : float
        Verified answers' allowed error share on the validation set (:func:`surrogate.basin_model.class_confidence`).
    seed : int
        Seeds every draw and the model.
    executor : optional
        Runs the labelling batches.
    model_params : dict, optional
        :class:`BasinSurrogate` parameters on top of the problem's own ``surrogate`` ones.
    checkpoints : path, optional
        A directory for round checkpoints (:class:`sampling.checkpoint.RoundStore`): every fit writes
        the labels so far, the model, the labeller's templates and the draws' state, and a run
        started again with the same problem and settings resumes after the last one, to the same
        model and labels as a run that was never stopped.  Other settings there are refused.
    progress : callable, optional
        ``progress(message)`` after each round.

    Returns
    -------
    BasinLearning

    Raises
    ------
    ValueError
        Naming a bad setting (before any label is made), or the settings in which ``checkpoints``
        differs from this run's.
    """
    for name, v, least in (("budget", budget, 20), ("pool", pool, 1), ("validation", validation, 10),
                           ("test", test, 1)):
        if isinstance(v, bool) or int(v) != v or v < least:
            raise ValueError(f"{name} must be a whole number >= {least}, got {v!r}")
    initial = max(int(budget) // 4, 10) if initial is None else int(initial)
    if not 2 <= initial <= budget:
        raise ValueError(f"initial must lie in 2..budget = {budget}, got {initial}")
    batch = max((int(budget) - initial) // 8, 1) if batch is None else int(batch)
    if batch < 1:
        raise ValueError(f"batch must be a positive whole number, got {batch}")
    params = {**getattr(problem, "surrogate", {}), **(model_params or {}), "seed": int(seed)}
    unknown = sorted(set(params) - set(BasinSurrogate._get_param_names()) | {"system", "classes"} & set(params))
    if unknown:
        raise ValueError(f"surrogate parameters {unknown} are not BasinSurrogate's (or are set by learn_basins)")
    model = BasinSurrogate(problem.system, **params)
    check_params(model)  # a bad value is named before any label is made
    settings = _settings(problem, budget=int(budget), initial=initial, batch=batch, pool=int(pool),
                         validation=int(validation), test=int(test), max_error=float(max_error), seed=int(seed),
                         model_params={k: v for k, v in params.items() if k != "seed"})
    t0 = time.perf_counter()
    store = None if checkpoints is None else RoundStore(checkpoints)
    labeller = BasinLabeller(problem, executor)
    run = None if store is None or not store.exists() else _resume(store, problem, settings, labeller)
    if run is None:
        ss = np.random.SeedSequence(int(seed))
        draws = [int(s.generate_state(1)[0]) for s in ss.spawn(3)]
        z_val, z_test = problem.sample(int(validation), draws[0]), problem.sample(int(test), draws[1])
        z = problem.sample(initial, draws[2])
        y_all = labeller(np.vstack([z, z_val, z_test]))
        y, y_val, y_test = np.split(y_all, [initial, initial + int(validation)])
        run = _Run(model, z, y, z_val, y_val, z_test, y_test, np.random.default_rng([int(seed), 7]), [], None)
        run.fit(labeller, progress)
        run.save(store, labeller, settings)
    elif progress is not None:
        progress(f"resumed after round {len(run.rounds)}: {len(run.z)} labels ({checkpoints})")
    dim_varied = max(int(np.sum(problem.sample_upper > problem.sample_lower)), 1)
    unit = problem.system.box.to_unit  # the box onto [-1, 1]
    while (k := min(batch, int(budget) - len(run.z))) > 0:
        cand = problem.sample(int(pool) * k, int(run.rng.integers(2**31)))
        score = run.model.uncertainty(cand, kind="entropy", out_of_domain="ignore")
        top = np.argsort(-score)[: 10 * k]
        radius = 0.5 / k ** (1.0 / max(dim_varied - 1, 1))
        pick = cand[top[select_diverse(unit(cand[top]), score[top], k, radius, avoid=unit(run.z))]]
        t_lab = time.perf_counter()
        run.y = np.concatenate([run.y, labeller(pick)])
        run.z = np.vstack([run.z, pick])
        run.rounds[-1]["label_seconds"] = round(time.perf_counter() - t_lab, 3)
        run.fit(labeller, progress)
        run.save(store, labeller, settings)
    model = run.model
    ok_val = run.y_val != UNDECIDED
    model.calibrate_verification(run.z_val[ok_val], run.y_val[ok_val].astype(str), max_error=max_error)
    scores = _test_scores(model, run.z_test, run.y_test, labeller)
    named = labeller.state()  # the templates and the attractors' kinds, as the checkpoints hold them
    model.metadata_.update(test=scores, templates=named["known"], attractors=named["attractors"])
    return BasinLearning(model=model, z=run.z, labels=run.y, rounds=run.rounds, test=scores, labeller=labeller,
                         seconds=time.perf_counter() - t0)


@dataclass
class _Run:
    """A learning run between rounds: the model, the labels so far, the sets, the draws' state."""

    model: BasinSurrogate
    z: np.ndarray
    y: np.ndarray
    z_val: np.ndarray
    y_val: np.ndarray
    z_test: np.ndarray
    y_test: np.ndarray
    rng: np.random.Generator
    rounds: list
    classes: tuple | None

    def fit(self, labeller: BasinLabeller, progress) -> None:
        """Refit on the labels so far (warm while the classes stay those of the last fit); one round recorded."""
        t_fit = time.perf_counter()
        warm = self.classes == tuple(labeller.classes)
        self.classes = tuple(labeller.classes)
        self.model.set_params(classes=self.classes)
        ok, ok_val = self.y != UNDECIDED, self.y_val != UNDECIDED
        self.model.fit(self.z[ok], self.y[ok].astype(str), warm_start=warm, z_val=self.z_val[ok_val],
                       y_val=self.y_val[ok_val].astype(str))
        rec = {"labels": int(len(self.z)), "classes": len(self.classes), "warm": bool(warm),
               "val_accuracy": self.model.metadata_["training"]["val_accuracy"],
               "train_seconds": round(time.perf_counter() - t_fit, 3)}
        self.rounds.append(rec)
        if progress is not None:
            progress(f"round {len(self.rounds)}: {len(self.z)} labels, {len(self.classes)} classes, "
                     f"validation accuracy {rec['val_accuracy']:.4f}")

    def save(self, store: RoundStore | None, labeller: BasinLabeller, settings: dict) -> None:
        """Checkpoint this round (nothing without a store)."""
        if store is None:
            return
        state = {"round": len(self.rounds), "rounds": self.rounds, "classes": list(self.classes),
                 "rng": self.rng.bit_generator.state, "settings": settings, "labeller": labeller.state()}
        data = {k: getattr(self, k) for k in ("z", "z_val", "z_test")}
        data.update({k: np.asarray(getattr(self, k), dtype=str) for k in ("y", "y_val", "y_test")})
        store.save(state, data, self.model)


def _settings(problem, **run) -> dict:
    """What a checkpoint must share with a run to resume it: the problem's system and labels, and ``run``'s settings
    (in their JSON form, as the checkpoint holds them)."""
    labels = {"system": problem.system.fingerprint, "horizon": problem.horizon, "transient": problem.transient,
              "known": _point_lists(problem.known), "options": problem.options,
              "sample": [problem.sample_lower.tolist(), problem.sample_upper.tolist()]}
    return json.loads(json.dumps({"labels": labels, **run}, default=str))


def _resume(store: RoundStore, problem, settings: dict, labeller: BasinLabeller) -> _Run:
    """The run checkpointed in ``store``, the labeller set as it was; a run of other settings is refused."""
    state, data, model_path = store.load()
    saved = state.get("settings", {})
    differ = sorted(k for k in set(saved) | set(settings) if saved.get(k) != settings.get(k))
    if differ:
        said = [k if isinstance(settings.get(k), dict) else f"{k} ({saved.get(k)!r} there, {settings.get(k)!r} here)"
                for k in differ]
        raise ValueError(f"the checkpoints in {store.dir} are of a run with other {', '.join(said)}: "
                         "give the same problem and settings to resume it, or another directory")
    model = BasinSurrogate.load(model_path, problem.system)
    labeller.restore(state["labeller"])
    rng = np.random.default_rng()
    rng.bit_generator.state = state["rng"]
    names = {k: np.asarray(data[k], dtype=object) for k in ("y", "y_val", "y_test")}  # as the labeller gives them
    return _Run(model, data["z"], names["y"], data["z_val"], names["y_val"], data["z_test"], names["y_test"], rng,
                list(state["rounds"]), tuple(state["classes"]))


def _test_scores(model: BasinSurrogate, z: np.ndarray, y: np.ndarray, labeller: BasinLabeller) -> dict:
    """Accuracy and verified answers of ``model`` on labelled test points (the undecided left out)."""
    ok = np.isin(y, model.classes_)
    z, y = z[ok], y[ok].astype(str)
    runs = labeller.runs
    ans = model.answer(z, verify=labeller, out_of_domain="ignore")
    plain = np.asarray(model.classes_, dtype=object)[ans.proba.argmax(1)]  # the model's own answers
    return {"n": int(ok.sum()), "undecided": int((~ok).sum()), "accuracy": float(np.mean(plain == y)),
            "verified_accuracy": float(np.mean(ans.label == y)), "sent": float(ans.verified.mean()),
            "solver_runs": int(labeller.runs - runs)}
