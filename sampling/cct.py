"""Critical clearing time from a surrogate of the post-fault system, checked by the solver.

The fault-on trajectory is one solver run (:func:`fault_on_samples`, every 1 ms, with its
time derivative, so that states between samples come from cubic Hermite interpolation).  Each
sample is mapped across the clearing switch and classified by a stability surrogate of the
post-fault system (anything with ``stable_proba(z)``, e.g. a trained
:class:`surrogate.StabilitySurrogate`); each change of class along the trajectory is refined
on the trajectory to ``tol`` with the surrogate alone (:func:`estimate_cct`).  The solver then
confirms each edge with a handful of simulations placed by the estimate
(:func:`guided_clearing`, the estimate's edges handed to :func:`solvers.faults.guided.confirm_edges`),
and :func:`verify_cct` puts the full ground-truth scan
(:func:`solvers.faults.clearing.clearing_windows`) beside it.  :func:`run_cct` is everything
``roa cct`` does: estimate, optional verification, the figures (paper Figs. 8-9) and a text
summary.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from solvers.faults.clearing import (
    ClearingResult, FaultOnSamples, cct_lines, check_resolution, check_seconds, clearing_windows,
    critical_clearing_time, fault_on_samples, refine_edges, windows_from,
)
from solvers.faults.edges import pass_points, wider_than
from solvers.faults.scenario import FaultScenario, fault_scenario
from solvers.faults.guided import GuidedResult, confirm_edges
from solvers.ode.system import DTYPE
from solvers.region.labels import DEFAULT_HORIZON

__all__ = [
    "FaultOnSamples", "CCTEstimate", "GuidedResult", "CCTVerification", "fault_on_samples", "estimate_cct",
    "guided_clearing", "verify_cct", "run_cct", "CCTRun", "train_post_fault", "load_post_fault_model",
]


def _scenario(s) -> FaultScenario:
    return s if isinstance(s, FaultScenario) else fault_scenario(s)


@dataclass
class CCTEstimate:
    """Clearing windows and CCT from a surrogate along the fault-on trajectory.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Clearing times classified on the trajectory grid [s].
    proba : ndarray, shape (m,)
        P(stable) after clearing at each [-] (0 where the state leaves the surrogate's domain).
    stable : ndarray of bool, shape (m,)
    windows : list of (float, float)
        Stable windows [s], edges refined to ``tol``.
    edges : list of (float, str)
        Each refined change of class, midway in its bracket [s], ``"exit"`` or ``"entry"``.
    cct : float or None
        End of the window that starts at tc = 0 [s]; 0.0 when tc = 0 is classified unstable; None
        when stable up to t_max (:func:`solvers.faults.clearing.critical_clearing_time`).
    t_max, step, tol, threshold : float
    seconds : float
        Time of the estimate itself (classification and refinement) [s], without the fault-on run
        and its mapping across the switch (:attr:`FaultOnSamples.seconds`).
    n_queries : int
        Surrogate queries.
    """

    t: np.ndarray
    proba: np.ndarray
    stable: np.ndarray
    windows: list
    edges: list
    cct: float | None
    t_max: float
    step: float
    tol: float
    threshold: float
    seconds: float
    n_queries: int
    name: str = "fault"

    def summary(self) -> str:
        ms = 1e3
        lines = [f"surrogate estimate ({self.name}): trajectory every {self.step * ms:g} ms up to "
                 f"{self.t_max * ms:.1f} ms, edges to {self.tol * ms:g} ms"]
        lines += cct_lines(self.cct, self.windows, self.t_max)
        lines.append(f"{self.n_queries} surrogate queries in {self.seconds * ms:.1f} ms")
        return "\n".join(lines)

    __str__ = summary


def _post_states(sc: FaultScenario, samples: FaultOnSamples, tc: np.ndarray) -> torch.Tensor:
    """The post-fault states of clearing at ``tc`` [s]: the samples' own where they hold them, mapped across the
    switch otherwise."""
    if samples.z_post is not None and samples.dz_post is not None:
        return samples.post_at(tc)
    return sc.to_post_fault(samples.at(tc), torch.as_tensor(tc, dtype=DTYPE))


def _post_valid(sc: FaultScenario, z: torch.Tensor) -> np.ndarray:
    """Which post-fault states are valid states inside the post-fault domain (the ones a model answers)."""
    return (sc.post_fault.is_state(z) & sc.post_fault.in_domain(z)).numpy()


def _classify(model, sc: FaultScenario, samples: FaultOnSamples, tc: np.ndarray, threshold: float,
              z_post: torch.Tensor | None = None):
    zp = _post_states(sc, samples, tc) if z_post is None else z_post
    p = np.zeros(len(tc))
    ok = _post_valid(sc, zp)
    if ok.any():
        p[ok] = model.stable_proba(zp[torch.as_tensor(ok)].numpy())
    return p, p >= threshold


#: New clearing times per bracket and pass of an estimate's refinement (:func:`refine_edges`).
REFINE_POINTS = 15
#: Most clearing times of the first refinement pass classified with the grid's unsure points, ahead
#: of knowing which brackets change class: beyond, they cost more than the model call they save
#: (a look ahead's cost per call and per row: benchmarks/README.md, "The clearing-time estimate in
#: one call past the screen").
PREFETCH_POINTS = 512


def _classify_grid_and_brackets(model, sc: FaultScenario, samples: FaultOnSamples, t: np.ndarray,
                                z_post: torch.Tensor, threshold: float, tol: float):
    """The grid's P(stable) and classes, and the classes of the first refinement pass's clearing times in
    every bracket whose class may change, in one call of ``model.stable_proba`` past its screen.

    A model with a look ahead pays most of a call's cost once per call, whatever its rows (80 right-hand
    sides at RK4's 20 steps).  Its screens (``model.screen_proba``) answer most of the grid on their own;
    a bracket of two grid points can change class only where one of them is not the screens' to answer
    or they answer them differently, so those brackets' first-pass points (as
    :func:`~solvers.faults.edges.refine_edges` places them) are classified with the grid's unsure
    points, where there are at most :data:`PREFETCH_POINTS` of them.  Returns ``(proba, stable,
    {clearing time: stable}, queries)``; the dict is empty for a model without a screen or with more
    such points (its refinement then calls the model again).
    """
    n = len(t)
    if getattr(model, "screen_", None) is None or not hasattr(model, "screen_proba"):
        return (*_classify(model, sc, samples, t, threshold, z_post), {}, n)
    ok = _post_valid(sc, z_post)
    p = np.zeros(n)
    zg = z_post.numpy()
    sure = ~ok
    if ok.any():
        ps = model.screen_proba(zg[ok])  # the screens' answers, in one pass: no call of the model
        sure[ok] = ~np.isnan(ps)
        p[ok] = np.nan_to_num(ps)
    y = p >= threshold
    may = (~sure[:-1] | ~sure[1:] | (y[:-1] != y[1:])) & wider_than(t, tol)
    k = np.nonzero(may)[0]
    rest = ~sure
    if not len(k) or len(k) * REFINE_POINTS > PREFETCH_POINTS:  # none to refine, or too many: as they come
        if rest.any():
            p[rest] = model.stable_proba(zg[rest])
        return p, p >= threshold, {}, n
    sub = pass_points(t, k, REFINE_POINTS)  # as refine_edges places them
    zs = _post_states(sc, samples, sub)
    ok_sub = _post_valid(sc, zs)
    z_call = np.vstack([zg[rest], zs.numpy()[ok_sub]])
    got = model.stable_proba(z_call) if len(z_call) else np.zeros(0)
    p[rest] = got[: int(rest.sum())]
    p_sub = np.zeros(len(sub))
    p_sub[ok_sub] = got[int(rest.sum()):]
    return p, p >= threshold, dict(zip(sub.tolist(), (p_sub >= threshold).tolist())), n + len(sub)


def estimate_cct(model, scenario, t_max: float, *, step: float = 1e-3, tol: float = 1e-4, threshold: float = 0.5,
                 samples: FaultOnSamples | None = None) -> CCTEstimate:
    """Surrogate estimate of the stable clearing windows and the CCT.

    Parameters
    ----------
    model : StabilitySurrogate or object with ``stable_proba(z) -> (batch,)``
        Classifier of the post-fault system (t = 0 at clearing), in its analysis coordinates.
    scenario : FaultScenario or PlantCase
    t_max : float
        Largest clearing time [s].
    step : float
        Spacing of the classified clearing times [s] (1 ms).
    tol : float
        Width to which each change of class is refined on the trajectory [s].
    threshold : float
        P(stable) at or above which a clearing time counts as stable [-].
    samples : FaultOnSamples, optional
        The fault-on trajectory, if already computed (:func:`fault_on_samples`).
    """
    sc = _scenario(scenario)
    if samples is None:
        samples = fault_on_samples(sc, t_max, step)
    t0 = time.perf_counter()
    on_grid = samples.t <= t_max + 1e-12
    t = samples.t[on_grid]
    zg = samples.z_post[torch.as_tensor(on_grid)] if samples.z_post is not None else _post_states(sc, samples, t)
    proba, y, known, n_q = _classify_grid_and_brackets(model, sc, samples, t, zg, threshold, tol)

    def ev(tc):
        nonlocal n_q
        keys = tc.tolist()
        out = np.array([known.get(x, False) for x in keys], dtype=bool)
        miss = np.array([x not in known for x in keys], dtype=bool)
        if miss.any():  # a later pass, or a model without a screen
            n_q += int(miss.sum())
            out[miss] = _classify(model, sc, samples, tc[miss], threshold)[1]
        return out

    tt, yy, _, _ = refine_edges(ev, t, y, tol, points_per_pass=REFINE_POINTS)
    windows = windows_from(tt, yy)
    edges = [(float(0.5 * (tt[k] + tt[k + 1])), "exit" if yy[k] else "entry") for k in np.nonzero(yy[1:] != yy[:-1])[0]]
    return CCTEstimate(t, proba, y, windows, edges, critical_clearing_time(tt, yy), float(t_max), float(step),
                       float(tol), float(threshold), time.perf_counter() - t0, n_q, sc.name)


def guided_clearing(scenario, estimate: CCTEstimate, **options) -> GuidedResult:
    """Confirm the edges of a surrogate estimate by simulation (:func:`solvers.faults.guided.confirm_edges`).

    ``options``: ``tol`` [s], ``horizon`` [s], ``rtol``, ``atol``, ``max_passes``, ``samples``
    (the fault-on samples, e.g. the estimate's).
    """
    return confirm_edges(_scenario(scenario), estimate.edges, estimate.t_max, bool(estimate.stable[0]),
                         bool(estimate.stable[-1]), **options)


@dataclass
class CCTVerification:
    """The surrogate estimate beside the ground truth.

    Attributes
    ----------
    estimate : CCTEstimate
    truth : ClearingResult
    guided : GuidedResult
    cct_error : float or None
        Estimate minus ground truth CCT [s] (None where either has no CCT).
    edge_errors : list of float
        Per ground-truth edge, the distance to the nearest estimated edge [s] (inf if none).
    all_windows_found : bool
    seconds_estimate, seconds_truth : float
    """

    estimate: CCTEstimate
    truth: ClearingResult
    guided: GuidedResult
    cct_error: float | None
    edge_errors: list
    all_windows_found: bool
    seconds_estimate: float
    seconds_truth: float

    def summary(self) -> str:
        ms = 1e3
        err = "n/a" if self.cct_error is None else f"{self.cct_error * ms:+.2f} ms"
        e = ", ".join(f"{v * ms:.2f}" for v in self.edge_errors) or "none"
        return "\n".join([
            self.estimate.summary(), "", "ground truth:", self.truth.summary(), "",
            f"CCT difference (estimate - truth): {err}; edge errors [ms]: {e}; "
            f"windows found: {len(self.estimate.windows)} of {len(self.truth.windows)}",
            f"ground truth: {self.truth.n_simulations} simulations in {self.seconds_truth:.1f} s; "
            f"surrogate-guided confirmation: {self.guided.n_simulations} simulations "
            f"(CCT {('n/a' if self.guided.cct is None else f'{self.guided.cct * ms:.1f} ms')})",
        ])

    __str__ = summary


class _LazyBar:
    """A progress bar (tqdm, on stderr) that appears with the first finished work, not before: an input
    refused before any work leaves the one-line error alone on stderr."""

    def __init__(self, desc: str, unit: str) -> None:
        self.desc, self.unit, self.bar = desc, unit, None

    def __call__(self, n: int) -> None:
        if self.bar is None:
            from tqdm.auto import tqdm

            self.bar = tqdm(desc=self.desc, unit=self.unit, leave=False)
        self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def verify_cct(model, scenario, t_max: float, resolution: float = 0.01, *, step: float = 1e-3, tol: float = 1e-4,
               threshold: float = 0.5, samples: FaultOnSamples | None = None, executor=None,
               progress: bool = False) -> CCTVerification:
    """Surrogate estimate, surrogate-guided confirmation and the ground-truth scan, side by side.

    Parameters
    ----------
    model, scenario, t_max, step, tol, threshold
        As :func:`estimate_cct`.
    resolution : float
        Grid step of the ground-truth scan [s].
    executor : object, optional
        Where the scan's post-fault batch runs (:func:`solvers.clearing_windows`); default here.
    progress : bool
        A progress bar of the ground-truth simulations (on stderr).
    """
    sc = _scenario(scenario)
    if samples is None:
        samples = fault_on_samples(sc, t_max, step)
    est = estimate_cct(model, sc, t_max, step=step, tol=tol, threshold=threshold, samples=samples)
    guided = guided_clearing(sc, est, tol=tol, samples=samples)
    t0 = time.perf_counter()
    bar = _LazyBar("ground truth", "sim") if progress else None
    try:
        truth = clearing_windows(sc, t_max, resolution, tol=tol, executor=executor, samples=samples,
                                 progress=bar)
    finally:
        if bar is not None:
            bar.close()
    secs = time.perf_counter() - t0
    t_edges = [b[0] for b in truth.brackets]
    e_edges = [e for e, _ in est.edges]
    errs = [min((abs(a - b) for b in e_edges), default=math.inf) for a in t_edges]
    cct_err = None if (est.cct is None or truth.cct is None) else est.cct - truth.cct
    return CCTVerification(est, truth, guided, cct_err, errs, len(est.windows) == len(truth.windows),
                           est.seconds, secs)


def train_post_fault(case, out=None, **options):
    """Train the post-fault stability surrogate: what ``roa train --case CASE --system post-fault`` does.

    The one training pipeline (:func:`sampling.training.train_system`: active learning,
    conservative threshold, verification margin, test metrics, files) on the post-fault plant of
    :func:`solvers.faults.scenario.fault_scenario` (t = 0 at clearing; its domain holds the fault-on
    states) and its A_ini, with the ``roa`` label (settles after clearing within 10 s) and the
    command's defaults.

    Parameters
    ----------
    case : PlantCase or FaultScenario
    out : path, optional
        Directory for checkpoints, the label store, ``model.pt``, ``metrics.json`` and figures.
    **options
        Passed to :func:`sampling.training.train_system` (``budget``, ``batch_size``, ``seed``,
        ``final_epochs``, ``progress``, ``executor``, ...).

    Returns
    -------
    model : StabilitySurrogate
    history : History
    scenario : FaultScenario
    """
    from .training import train_system

    sc = _scenario(case)
    plant_case = sc.case
    options.setdefault("kind", "roa")
    options.setdefault("horizon", getattr(plant_case, "horizon", DEFAULT_HORIZON))
    attrs = {"system": "post-fault", "case_name": sc.name, "case": sc.name}
    res = train_system(sc.post_fault, sc.ellipsoid, out=out, name=sc.name, store_attrs=attrs,
                       extra_metrics={"system": "post-fault"}, **options)
    return res.model, res.history, sc


def load_post_fault_model(path, scenario):
    """A saved surrogate of the scenario's post-fault system (``roa train --system post-fault``).

    Parameters
    ----------
    path : path
        ``model.pt`` written by :meth:`surrogate.StabilitySurrogate.save`.
    scenario : FaultScenario or PlantCase

    Raises
    ------
    FileNotFoundError
        If there is no file at ``path``.
    ValueError
        If it is no surrogate file, or was trained for another system (the pre-fault plant,
        another case): the message names both fingerprints.
    """
    from surrogate import StabilitySurrogate
    from surrogate.model_file import SystemMismatch

    sc = _scenario(scenario)
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"model {str(path)!r}: no such file")
    try:
        return StabilitySurrogate.load(path, system=sc.post_fault)   # one read, the fingerprint checked there
    except SystemMismatch as exc:
        raise ValueError(
            f"model {str(path)!r} was trained for system fingerprint {exc.saved}, not for the post-fault plant of "
            f"{sc.name!r} ({exc.given}); train one with roa train --system post-fault"
        ) from None


@dataclass
class CCTRun:
    """What ``roa cct`` produced (:func:`run_cct`).

    Attributes
    ----------
    estimate : CCTEstimate
    verification : CCTVerification or None
        With ``verify=True``: the guided confirmation and the ground truth beside the estimate.
    samples : FaultOnSamples
        The one fault-on run every part used.
    text : str
        The summary the command prints.
    files : list of Path
        Figures and ``cct.txt`` written (none without ``out``).
    """

    estimate: CCTEstimate
    verification: CCTVerification | None
    samples: FaultOnSamples
    text: str
    files: list = field(default_factory=list)

    @property
    def cct(self) -> float | None:
        """The CCT [s]: the ground truth's with ``verify=True``, else the surrogate estimate's."""
        return self.estimate.cct if self.verification is None else self.verification.truth.cct

    def __str__(self) -> str:
        return self.text


def run_cct(model, scenario, t_max: float = 1.2, *, out=None, verify: bool = False, resolution: float = 0.01,
            step: float = 1e-3, tol: float = 1e-4, threshold: float = 0.5, executor=None,
            progress: bool = False) -> CCTRun:
    """Everything ``roa cct`` does: estimate, optional verification, Figs. 8-9 and a summary.

    One fault-on run (:func:`solvers.faults.clearing.fault_on_samples`) serves the estimate, the guided
    confirmation, the ground-truth scan and the figures.

    Parameters
    ----------
    model : StabilitySurrogate
        Surrogate of the post-fault system.
    scenario : FaultScenario or PlantCase
    t_max : float
        Largest clearing time [s].
    out : path, optional
        Directory for ``fault_trajectory.png`` (Fig. 8), ``clearing_traces.png`` (Fig. 9) and
        ``cct.txt``.
    verify : bool
        Also run the surrogate-guided confirmation and the ground-truth scan.
    resolution, step, tol, threshold, executor, progress
        As :func:`verify_cct`.

    Returns
    -------
    CCTRun
    """
    from .plots import plot_clearing_traces, plot_fault_trajectory

    t_max, resolution, step, tol = check_seconds(t_max=t_max, resolution=resolution, step=step, tol=tol)
    if verify:
        check_resolution(t_max, resolution)
    if not 0 < threshold < 1:
        raise ValueError(f"threshold must lie in (0, 1), got {threshold!r}")
    sc = _scenario(scenario)
    samples = fault_on_samples(sc, t_max, step)
    if verify:
        ver = verify_cct(model, sc, t_max, resolution, step=step, tol=tol, threshold=threshold, samples=samples,
                         executor=executor, progress=progress)
        est, text = ver.estimate, ver.summary()
    else:
        ver, est = None, estimate_cct(model, sc, t_max, step=step, tol=tol, threshold=threshold, samples=samples)
        text = est.summary()
    files = []
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        import matplotlib.pyplot as plt

        fig = plot_fault_trajectory(sc, samples, est, model=model)
        fig.savefig(out / "fault_trajectory.png", dpi=110)
        plt.close(fig)
        edges = [e for e, _ in est.edges]
        fig = plot_clearing_traces(sc, edges, delta=max(2 * tol, 1e-3), samples=samples)
        fig.savefig(out / "clearing_traces.png", dpi=110)
        plt.close(fig)
        (out / "cct.txt").write_text(text + "\n")
        files = [out / "fault_trajectory.png", out / "clearing_traces.png", out / "cct.txt"]
    return CCTRun(est, ver, samples, text, files)
