"""The one training pipeline: learn, calibrate, verify margin, test sets, metrics, files.

:func:`train_system` is what ``roa train`` does for any system and initial region (the steady
plant, the post-fault plant of a fault, any :class:`solvers.ODESystem`): active learning
(:class:`sampling.learner.ActiveLearner`), the conservative threshold on the validation points,
the verification margin on the band validation points, the test metrics on fresh solver-labelled
points, and, with an output directory, ``model.pt``, ``metrics.json`` and the two figures.
:func:`train_case` picks the system of a plant case (``--system``); ``roa train`` and
:func:`sampling.cct.train_post_fault` call it, and the command only parses and prints.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from solvers.region.labels import DEFAULT_HORIZON

from .defaults import (
    CONFIDENCE, DEFAULT_BUDGET, DEFAULT_KIND, MAX_FALSE_STABLE, ROUND_EPOCHS,
    TRAIN_BATCH_SIZE, TRAIN_HIDDEN, budget_settings, defaults_for, resolve_auto,
)
from .evaluation import reverse_time_ends
from .locks import output_lock
from .report import summary_lines

__all__ = ["TrainResult", "train_system", "train_case", "VERIFY_MAX_ERROR", "TEST_POINTS"]

#: Share of band validation points allowed wrong when the verification margin is chosen.
VERIFY_MAX_ERROR = 0.0005
#: Fresh uniform points of the test metrics (and a tenth of them, at least 200, in the band).
TEST_POINTS = 20000


@dataclass
class TrainResult:
    """What a training run produced.

    Attributes
    ----------
    model : StabilitySurrogate
        Calibrated (threshold, verification margin), with its test metrics in ``metadata_``.
    history : History
    metrics : dict
        What ``metrics.json`` holds.
    system, ellipsoid
        The system learned and its initial region.
    files : list of Path
        Files written (none without ``out``).
    """

    model: object
    history: object
    metrics: dict
    system: object
    ellipsoid: object
    files: list = field(default_factory=list)

    def summary(self) -> str:
        """The run in a few lines, as ``roa train`` prints it (:func:`sampling.report.summary_lines`)."""
        return "\n".join(summary_lines(self.metrics, self.history, self.files))


def train_system(system, ellipsoid, *, out=None, kind: str = "tlroa", horizon: float = DEFAULT_HORIZON,
                 roa_horizon: float | None = None,
                 budget: int = DEFAULT_BUDGET, batch_size: int | None = None, seed: int = 0,
                 baseline: bool = False, progress: bool = False, final_epochs: int | None = None,
                 round_epochs: int = ROUND_EPOCHS, max_false_stable: float = MAX_FALSE_STABLE,
                 confidence: float = CONFIDENCE, verify_max_error: float = VERIFY_MAX_ERROR,
                 test_points: int = TEST_POINTS, executor=None, store=None, store_attrs: dict | None = None,
                 run_name: str | None = None, name: str | None = None,
                 extra_metrics: dict | None = None, along="auto", replay: float | None = None,
                 lookahead="auto", screen: bool = True) -> TrainResult:
    """Train, calibrate and test the stability surrogate of ``system`` (the pipeline of ``roa train``).

    Parameters
    ----------
    system : ODESystem
    ellipsoid : Ellipsoid
        Its initial region A_ini.
    out : path, optional
        Directory for checkpoints (a run found there resumes), ``labels.zarr`` (unless ``store``),
        ``model.pt``, ``metrics.json``, ``learning_curve.png`` and ``labelled_points.png``.
        None: nothing is written.
    kind : {"tlroa", "roa"}
    horizon : float
        TLRoA horizon T [s] (also the reverse runs' horizon).
    roa_horizon : float, optional
        For ``kind="roa"``: the labels settle within it [s] (default 10 s).
    budget : int
        Training labels (simulations: the along labels do not count).
    batch_size : int, optional
        Labels per round (default :func:`sampling.defaults.defaults_for` the system).
    seed : int
    baseline : bool
        Also train the uniform-sampling baseline.
    progress : bool
    final_epochs : int, optional
        Epochs of the last fit (default :func:`sampling.defaults.defaults_for` the system).
    round_epochs : int
    max_false_stable, confidence : float
        Target of the conservative threshold [-] and the probability it holds with (0: on the
        validation points).
    verify_max_error : float
        Share of band validation points allowed wrong by verified answers [-].
    test_points : int
        Fresh uniform test points (a tenth, at least 200, in the band).
    executor : object, optional
        Where labelling runs (:func:`solvers.label_details`).
    store : path, optional
        Labelled-data store (default ``out/labels.zarr``; none without ``out``).
    store_attrs : dict, optional
        Extra attributes of the store's run (what produced it).
    run_name : str, optional
        The run's group in the store (default ``KIND-THORIZON-seedSEED``).
    name : str, optional
        Name in ``metrics.json`` (default the system's).
    extra_metrics : dict, optional
        More fields of ``metrics.json`` (e.g. which system of a case).
    along : sequence of float, "auto" or None
        Times [s] at which the states the runs pass are labelled too (:class:`~sampling.learner.ActiveLearner`'s
        ``along``); ``"auto"``: :func:`sampling.defaults.defaults_for` the system; None: none.
    replay : float, optional
        Warm fits of the rounds on the new points and at most this many times as many earlier
        ones (:class:`~sampling.learner.ActiveLearner`'s ``replay``); None: on all points.
    lookahead : float, "auto" or None
        The surrogate reads each point as the system's state this long after it [s]
        (``StabilitySurrogate``'s ``lookahead``); ``"auto"`` and None as for ``along``.
    screen : bool
        Distil a screen, the first stage of the model's answers, where the model has a look ahead
        (:func:`sampling.screening.add_screen`, after the threshold and the verification margin).

    Returns
    -------
    TrainResult
    """
    from contextlib import nullcontext

    from surrogate import StabilitySurrogate
    from surrogate.files import atomic_write_json, remove_orphans

    from .checkpoint import RoundStore
    from .learner import ActiveLearner
    from .metrics import test_metrics
    from .plots import plot_labelled_points, plot_learning_curve
    from .store import LabelStore

    out = None if out is None else Path(out)
    before, guard = 0.0, nullcontext()
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        guard = output_lock(out)  # one run per --out: a second would resume the first's checkpoints mid-run
        remove_orphans(out)  # temporary files of a killed run
        before = RoundStore(out / "checkpoints").seconds_done()
    with guard:
        t0 = time.perf_counter()
        auto = defaults_for(system)
        small = budget_settings(auto, budget)
        along, lookahead = resolve_auto(along, auto["along"]), resolve_auto(lookahead, auto["lookahead"])
        template = StabilitySurrogate(system, hidden=TRAIN_HIDDEN, batch_size=TRAIN_BATCH_SIZE, seed=seed,
                                      out_of_domain="ignore", lookahead=lookahead)
        run_name = f"{kind}-T{horizon:g}-seed{seed}" if run_name is None else run_name  # '' is refused by the store
        store_path = store if store is not None else (None if out is None else out / "labels.zarr")
        opened = nullcontext(None) if store_path is None else LabelStore(
            store_path, run_name, fingerprint=system.fingerprint, dim=system.dim,
            attrs={**(store_attrs or {}), "kind": kind, "horizon": horizon, "seed": seed, "names": list(system.names)})
        with opened as st:
            batch_size = auto["batch_size"] if batch_size is None else batch_size
            final_epochs = auto["final_epochs"] if final_epochs is None else final_epochs
            learner = ActiveLearner(
                system, template, horizon=horizon, kind=kind, roa_horizon=roa_horizon, seed=seed,
                workdir=None if out is None else out / "checkpoints", ellipsoid=ellipsoid, baseline=baseline,
                progress=progress, final_epochs=final_epochs, round_epochs=round_epochs, executor=executor, store=st,
                along=along, replay=replay, n_val_band=auto["n_val_band"], patience=auto["patience"],
                band_crossings=small["band_crossings"], reverse_pool=small["reverse_pool"],
            )
            model, history = learner.run(label_budget=budget, batch_size=batch_size)
            t_learn = time.perf_counter()
            cal, margin, screen_s = _calibrate(model, learner, max_false_stable, confidence, verify_max_error,
                                               small if screen else None, seed)
            rng, crossings = np.random.default_rng([seed, 10_000]), small["band_crossings"]  # fresh runs: none of the training's
            tm = test_metrics(model, learner.labeller_for("test"), system.lower, system.upper, rng,
                              n_uniform=test_points, n_band=max(200, test_points // 10), crossings=crossings,
                              stable=reverse_time_ends(system, learner.ellipsoid, horizon, crossings, rng))
            t_test = time.perf_counter()
        metrics = {
            "case": name or system.name, "fingerprint": system.fingerprint, **(extra_metrics or {}), "kind": kind,
            "horizon_s": horizon, "label_horizon_s": learner.label_horizon, "seed": seed, "label_budget": budget,
            "batch_size": batch_size, "final_epochs": final_epochs,
            "labels_used": history.rounds[-1]["labels_used"], "rounds": len(history.rounds) - 1,
            "along_s": list(learner.along), "lookahead_s": lookahead,
            "training_points": int(history.rounds[-1]["n_points"]),
            # labels whose runs ended for a numerical reason (step limit, failed step): not trained on
            "undecided_labels": int(sum(r.get("undecided", 0) for r in history.rounds)),
            "label_outcomes": _outcome_totals(history.rounds),
            "stopped": history.stopped, "threshold": cal.to_dict(), "verify_margin": list(margin),
            "screen": None if model.screen_ is None else model.screen_.to_dict(), "test": tm,
            "history": history.to_dict(),
        }
        model.metadata_["test_metrics"] = tm
        files = []
        if out is not None:
            model.save(out / "model.pt")
            plot_learning_curve(history, out / "learning_curve.png")
            plot_labelled_points(system, learner.data_["z"], learner.data_["y"], out / "labelled_points.png")
            files = [out / "model.pt", out / "metrics.json", out / "learning_curve.png", out / "labelled_points.png"]
        t_end = time.perf_counter()
        rounds = history.rounds
        metrics["seconds"] = round(t_end - t0 + before, 1)  # a resumed run counts the rounds earlier processes finished
        metrics["phase_seconds"] = {**_phases(rounds, t0, t_learn, t_test, t_end), "screen": round(screen_s, 1)}
        if out is not None:
            atomic_write_json(out / "metrics.json", metrics)
        return TrainResult(model, history, metrics, system, ellipsoid, files)


def _calibrate(model, learner, max_false_stable, confidence, verify_max_error, sizes: dict | None, seed: int):
    """The learned model's threshold and verification margin on the learner's validation points, then its
    screen (of ``sizes["screen_fit"]`` training and ``sizes["screen_cal"]`` held-out points per kind,
    :func:`~sampling.defaults.budget_settings`; None: none) where it has a look ahead; returns
    ``(ThresholdResult, margin, seconds of the screen)``."""
    from .screening import add_screen

    val = learner.validation_
    zv = np.vstack([val["uniform"].z, val["band"].z])
    yv = np.concatenate([val["uniform"].y, val["band"].y])
    groups = np.repeat(["uniform", "band"], [len(val["uniform"].y), len(val["band"].y)])
    cal = model.calibrate(zv, yv, max_false_stable=max_false_stable, groups=groups, confidence=confidence or None)
    margin = model.calibrate_verification(val["band"].z, val["band"].y, max_error=verify_max_error)
    t = time.perf_counter()
    if sizes and model.lookahead_ is not None:  # the first stage of its answers, where a query pays a flow
        add_screen(model, learner.data_["z"], seed, n_fit=sizes["screen_fit"], n_cal=sizes["screen_cal"],
                   at=sizes["screen_at"], epochs=sizes["screen_epochs"], ellipsoid=learner.ellipsoid,
                   horizon=learner.horizon)
    return cal, margin, time.perf_counter() - t


def _outcome_totals(rounds) -> dict[str, int]:
    """Why the run's forward labels stopped, summed over its rounds (``{"settled": ..., "pole slip": ...}``)."""
    return dict(sum((Counter(r.get("outcomes", {})) for r in rounds), Counter()).most_common())


def _phases(rounds, t0, t_learn, t_test, t_end) -> dict:
    """Where a run's time went [s] (this process only: a resumed run counts its part)."""
    return {"active_learning": round(t_learn - t0, 1),
            "labelling_in_rounds": round(sum(r["label_seconds"] for r in rounds), 1),
            "training_in_rounds": round(sum(r["train_seconds"] for r in rounds), 1),
            "calibration_and_test_sets": round(t_test - t_learn, 1), "save_and_figures": round(t_end - t_test, 1)}


def train_case(case, system: str = "pre-fault", *, kind: str | None = None, horizon: float | None = None,
               case_spec: str | None = None, engine: str | None = None, **options) -> TrainResult:
    """:func:`train_system` on the system ``system`` of a plant case (what ``roa train --case`` does).

    Parameters
    ----------
    case : PlantCase
    system : {"pre-fault", "post-fault"}
        :func:`sampling.systems.system_for_case`.
    kind : {"tlroa", "roa"}, optional
        Default :data:`sampling.defaults.DEFAULT_KIND` of ``system``.
    horizon : float, optional
        Default the case's.
    case_spec : str, optional
        How the case was named (``"seed"`` or a file path), recorded in the store's run.
    engine : {"fused", "elementwise", "compiled"}, optional
        The plant's engine (the same labels; default ``WPP_ROA_RHS``, else "fused").
    **options
        Passed to :func:`train_system`.
    """
    from .systems import system_for_case

    sys_, ell = system_for_case(case, system, engine=engine)
    kind = DEFAULT_KIND[system] if kind is None else kind
    horizon = case.horizon if horizon is None else float(horizon)
    attrs = {"case": case_spec or case.name, "case_name": case.name, "system": system,
             **options.pop("store_attrs", {})}
    return train_system(sys_, ell, kind=kind, horizon=horizon, store_attrs=attrs, name=case.name,
                        extra_metrics={"system": system}, **options)
