"""Verified queries against the plain ensemble and the solver alone, on a trained seed-case model.

Loads a model written by ``roa train`` with its system and labelling
(:func:`sampling.systems.load_with_labeller`), draws fresh solver-labelled test points (uniform in
the domain and in the boundary band, :mod:`sampling.evaluation`) and prints side by side, for the
plain ensemble at its threshold and for ``predict(z, verify=True)`` with the model's margin:

* accuracy, false-stable rate and its 95 % Clopper-Pearson upper bound, on uniform and band points;
* the fraction of points sent to the solver;
* the throughput of uniform queries [points/s] (the verified path calls the solver for its unsure
  points inside the timing), next to the solver labelling every point;
* the label noise near the boundary: band points relabelled at a tight tolerance (1e-9), and the
  plain ensemble's band accuracy against those labels (what limits band accuracy, issue 10).

With ``--slack-sweep N``, it instead chooses the margin afresh on the first N band points (as
``roa train`` does on its band validation points, :func:`surrogate.verify.verification_margin`)
and prints, for each slack (in log-odds, and as the former fixed share of p), the unsure interval
of p and, on the other band points and on the uniform ones, the share sent to the solver and the
verified accuracy.

Run: ``python benchmarks/bench_verify.py [--model runs/seed/model.pt] [--queries 200000]``, or
``python benchmarks/bench_verify.py --model runs/d8/model.pt --band 20000 --slack-sweep 4000``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the checkout this script sits in

from sampling.evaluation import band_test_set, uniform_test_set  # noqa: E402
from sampling.systems import labeller_for_model, load_with_labeller  # noqa: E402
from sampling.metrics import false_stable_bound  # noqa: E402
from surrogate.verify import as_margin, unsure, verification_margin  # noqa: E402

LOG_ODDS_SLACKS = (0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 6.0)
P_SLACKS = (0.05, 0.1, 0.15)  # the margin's former slack, a share of p added to each side


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="runs/seed/model.pt", help="model file written by roa train")
    ap.add_argument("--uniform", type=int, default=20000, help="uniform test points")
    ap.add_argument("--band", type=int, default=4000, help="band test points")
    ap.add_argument("--queries", type=int, default=200_000, help="uniform points of the throughput test")
    ap.add_argument("--seed", type=int, default=123)
    ap.add_argument("--margin", type=float, nargs="+", default=None,
                    help="verification margin, one number or below and above the threshold (default: the model's)")
    ap.add_argument("--slack-sweep", type=int, default=None, metavar="N",
                    help="choose the margin on the first N band points for several slacks; score on the rest")
    ap.add_argument("--max-error", type=float, default=0.0005,
                    help="with --slack-sweep: allowed share of wrong answers on the N points")
    args = ap.parse_args()
    torch.set_num_threads(1)

    model = load_with_labeller(args.model)
    if args.margin is not None:
        model.verify_margin_ = as_margin(args.margin)
    system, label_fn = model.system, model.label_fn_
    thr = model.decision_threshold
    rng = np.random.default_rng(args.seed)
    sets = {"uniform": uniform_test_set(label_fn, system.lower, system.upper, args.uniform, rng),
            "band": band_test_set(label_fn, system.lower, system.upper, args.band, rng)}

    if args.slack_sweep is not None:
        return _slack_sweep(model, sets, thr, args.slack_sweep, args.max_error)
    below, above = model.verify_margin_
    print(f"model {args.model}: threshold {thr:.4g}, verified where {thr - below:.4g} < p < {thr + above:.4g}; "
          f"{torch.get_num_threads()} thread, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}\n")
    head = f"{'':22}{'accuracy [%]':>14}{'false-stable':>14}{'95 % bound':>12}{'to solver [%]':>15}"
    print(head)
    print("-" * len(head))
    for name, ts in sets.items():
        plain = model.predict(ts.z, out_of_domain="ignore")
        ver, sent = model.predict(ts.z, out_of_domain="ignore", verify=True, return_verified=True)
        for what, pred, frac in (("ensemble", plain, 0.0), ("verified", ver, sent.mean())):
            r = false_stable_bound(pred, ts.y)
            print(f"{name + ', ' + what:22}{100 * r['accuracy']:>14.3f}{r['false_stable_rate']:>14.5f}"
                  f"{r['false_stable_upper_95']:>12.5f}{100 * frac:>15.2f}   (n = {r['n']})")

    zq = rng.uniform(system.lower, system.upper, (args.queries, system.dim))
    model.predict(zq[:1000], verify=True)
    t = time.perf_counter()
    model.predict(zq, out_of_domain="ignore")
    t_plain = time.perf_counter() - t
    t = time.perf_counter()
    _, sent = model.predict(zq, out_of_domain="ignore", verify=True, return_verified=True)
    t_ver = time.perf_counter() - t
    n_sol = min(args.queries, 20000)
    t = time.perf_counter()
    label_fn(zq[:n_sol])
    t_sol = time.perf_counter() - t
    print(f"\nuniform queries ({args.queries:,} points; solver alone on {n_sol:,}):")
    print(f"  ensemble      {args.queries / t_plain:>12,.0f} points/s")
    print(f"  verified      {args.queries / t_ver:>12,.0f} points/s  ({100 * sent.mean():.2f} % sent to the solver; "
          f"{t_plain / t_ver:.3f} x the ensemble's rate, {t_sol / n_sol * args.queries / t_ver:.0f} x the solver's)")
    print(f"  solver alone  {n_sol / t_sol:>12,.0f} points/s")

    band = sets["band"]
    tight = labeller_for_model(model, system, rtol=1e-9, atol=1e-9, ellipsoid=label_fn.options["ellipsoid"])
    t = time.perf_counter()
    y_tight = np.asarray(tight(band.z), dtype=bool)
    plain = model.predict(band.z, out_of_domain="ignore")
    p05 = model.predict(band.z, threshold=0.5, out_of_domain="ignore")
    print(f"\nlabel noise on the {len(band.y)} band points (relabelled at rtol = atol = 1e-9 in "
          f"{time.perf_counter() - t:.0f} s): {int((y_tight != band.y).sum())} labels differ from the default tolerance's")
    print(f"  plain ensemble band accuracy at 0.5: {100 * (p05 == band.y).mean():.2f} % against the default labels, "
          f"{100 * (p05 == y_tight).mean():.2f} % against the tight ones (at the threshold: "
          f"{100 * (plain == band.y).mean():.2f} / {100 * (plain == y_tight).mean():.2f} %)")


def _slack_sweep(model, sets, thr: float, n_val: int, max_error: float) -> None:
    """Margins chosen on ``n_val`` band points with each slack, scored on the remaining band and uniform points."""
    band, uni = sets["band"], sets["uniform"]
    if not 0 < n_val < len(band.y):
        raise SystemExit(f"--slack-sweep takes 0 < N < --band ({len(band.y)}), got {n_val}")
    pb = model.stable_proba(band.z, out_of_domain="ignore")
    pu = model.stable_proba(uni.z, out_of_domain="ignore")
    pv, yv, pt, yt = pb[:n_val], band.y[:n_val], pb[n_val:], band.y[n_val:]
    raw = verification_margin(pv, yv, thr, max_error)
    print(f"threshold {thr:.4g}; the ensemble alone is right on {100 * ((pb >= thr) == band.y).mean():.2f} % of "
          f"{len(band.y)} band points (around {band.crossings} crossings) and {100 * ((pu >= thr) == uni.y).mean():.3f} % "
          f"of {len(uni.y)} uniform points; {100 * ((pb > 0.01) & (pb < 0.99)).mean():.1f} % of the band points have "
          f"0.01 < p < 0.99")
    sure_wrong = ((pb < 0.001) & band.y) | ((pb > 0.999) & ~band.y)
    print(f"sure and wrong: {int(sure_wrong.sum())} band points ({100 * sure_wrong.mean():.2f} %) have p < 0.001 "
          f"though stable or p > 0.999 though unstable")
    print(f"margin chosen on {n_val} band points (at most {100 * max_error:g} % wrong), "
          f"scored on {len(yt)} other band points and {len(uni.y)} uniform points\n")
    head = f"{'slack':>18}{'p from':>10}{'p to':>10}{'band to solver':>16}{'band acc. [%]':>15}" \
           f"{'wrong':>7}{'uniform to solver':>19}{'uniform acc. [%]':>18}"
    print(head)
    print("-" * len(head))
    rows = [(f"{s:g} log-odds", verification_margin(pv, yv, thr, max_error, s)) for s in LOG_ODDS_SLACKS]
    rows += [(f"{s:g} of p", raw if raw == (0.0, 0.0) else (raw[0] + s, raw[1] + s)) for s in P_SLACKS]
    for name, m in rows:
        cells = []
        for p, y in ((pt, yt), (pu, uni.y)):
            sent = unsure(p, thr, m)
            pred = np.where(sent, y, p >= thr)
            cells.append((100 * sent.mean(), 100 * (pred == y).mean(), int((pred != y).sum())))
        (sb, ab, wb), (su, au, _) = cells
        print(f"{name:>18}{thr - m[0]:>10.4g}{thr + m[1]:>10.6g}{sb:>15.2f}%{ab:>15.3f}{wb:>7}{su:>18.2f}%{au:>18.3f}")


if __name__ == "__main__":
    main()
