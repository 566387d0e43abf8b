"""What ``roa train`` prints: the summary of a training run, from its metrics and history alone."""

from __future__ import annotations

from surrogate.verify import covers_everything

__all__ = ["summary_lines"]


def summary_lines(metrics: dict, history, files=()) -> list[str]:
    """The lines summing up a training run (:class:`sampling.training.TrainResult`).

    Parameters
    ----------
    metrics : dict
        What ``metrics.json`` holds (``TrainResult.metrics``).
    history : History
        The run's rounds (``TrainResult.history``).
    files : sequence of path
        The files written, named on the last line.
    """
    tm, thr = metrics["test"], metrics["threshold"]
    cal_threshold, margin = thr["threshold"], metrics["verify_margin"]
    u, b = tm["uniform"]["at_0.5"], tm["band"]["at_0.5"]
    along = metrics["along_s"]
    lines = [f"case {metrics['case']}: {metrics['labels_used']} labels in {metrics['rounds']} rounds ({history.stopped})"
             + (f"; {metrics['training_points']} training points with the states the runs passed at "
                f"{', '.join(f'{1e3 * a:g}' for a in along)} ms" if along else "")]
    if metrics["label_outcomes"]:
        lines.append("forward runs (training and validation): "
                     + ", ".join(f"{k:,} {name}" for name, k in metrics["label_outcomes"].items()))
    if metrics["undecided_labels"]:
        lines.append(f"{metrics['undecided_labels']} labels not decided (their runs ended for a numerical reason: the "
                     "step limit, a failed step) were left out of training")
    lines.append(f"test accuracy  uniform {100 * u['accuracy']:.2f} %  (n = {u['n']}),  "
                 f"band {100 * b['accuracy']:.2f} %  (n = {b['n']}, half-width {tm['band_width']:g} of the domain)")
    lines.append(f"false-stable / false-unstable at 0.5: uniform {u['false_stable_rate']:.4f} / "
                 f"{u['false_unstable_rate']:.4f}, band {b['false_stable_rate']:.4f} / {b['false_unstable_rate']:.4f}")
    if "at_threshold" in tm["uniform"]:
        lines += _threshold_lines(tm, thr)
    if "verified" in tm["band"]:
        uv, bv = tm["uniform"]["verified"], tm["band"]["verified"]
        lo, hi = cal_threshold - margin[0], cal_threshold + margin[1]
        where = ("at every point: the margin covers (0, 1)" if covers_everything(cal_threshold, margin)
                 else f"where {lo:.3g} < p < {hi:.3g}")
        lines.append(f"verified queries (solver {where}): band accuracy {100 * bv['accuracy']:.2f} % with "
                     f"{100 * bv['fraction_verified']:.1f} % sent to the solver, uniform {100 * uv['accuracy']:.2f} % "
                     f"with {100 * uv['fraction_verified']:.2f} %")
    if "screened" in tm["uniform"]:
        steps = (metrics.get("screen") or {}).get("stages") or [{"steps": 0}]
        where = "the point itself" + "".join(f", after {d['steps']}" for d in steps if d.get("steps"))
        lines.append(f"screens (networks on {where}{' look-ahead steps' if len(steps) > 1 else ''}, "
                     f"{metrics['phase_seconds']['screen']:.0f} s): answer for the model on "
                     f"{100 * tm['uniform']['screened']:.1f} % of uniform and {100 * tm['band']['screened']:.1f} % of "
                     "band test points")
    if history.baseline:
        bl = history.baseline[-1]
        lines.append(f"uniform baseline at {bl['labels_used']} labels: validation band accuracy "
                     f"{100 * bl['val_band']['accuracy']:.2f} %  (active learning "
                     f"{100 * history.rounds[-1]['val_band']['accuracy']:.2f} %)")
    written = ", ".join([str(files[0]), *(f.name for f in files[1:])]) if files else "nothing (no output directory)"
    lines.append(f"{metrics['seconds']:.0f} s; wrote {written}")
    return lines


def _threshold_lines(tm: dict, thr: dict) -> list[str]:
    """The conservative threshold's lines: what it holds, its accuracy and its false-stable bound."""
    uc, bc = tm["uniform"]["at_threshold"], tm["band"]["at_threshold"]
    target, conf, t = thr["max_false_stable"], thr.get("confidence"), thr["threshold"]
    held = f"with {100 * conf:g} % confidence" if conf else "on validation points"
    lines = []
    if t > 1:
        lines.append(f"no threshold in [0, 1] keeps the false-stable rate <= {target:g} {held}: the model calls "
                     "nothing stable (its threshold is stored just above 1); train longer or allow a larger "
                     "--max-false-stable")
    lines.append(f"conservative threshold {t:.3f} (false-stable <= {target:g} {held}, on uniform and on band points): "
                 f"accuracy uniform {100 * uc['accuracy']:.2f} %, band {100 * bc['accuracy']:.2f} %; "
                 f"false-stable uniform {uc['false_stable_rate']:.4f}, band {bc['false_stable_rate']:.4f}")
    lines.append(f"false-stable rate at the threshold, 95 % upper bound (Clopper-Pearson): "
                 f"uniform {100 * uc['false_stable_upper_95']:.3f} % ({uc['n_false_stable']} of {uc['n_unstable']}), "
                 f"band {100 * bc['false_stable_upper_95']:.3f} % ({bc['n_false_stable']} of {bc['n_unstable']})")
    return lines
