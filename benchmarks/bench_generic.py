"""Generic ODEs as their users pose them: a driven pendulum (strict and wrapped labels, learned), a friction oscillator.

    python benchmarks/bench_generic.py [--points 2000] [--budget 5000] [--test 5000] [--horizon 1000]
        [--friction-points 2000] [--skip-learn] [--json out.json]

The basin-stability literature's damped driven pendulum (damping 0.1, torque 0.5, K = 1; box
theta in theta* +- pi, omega in [-10, 10] rad/s; horizon 1000 s), declared with a periodic angle
(``ODESystem(..., periodic={0: 2 pi})``), on one core, side by side in one run:

* labels/s of ``solvers.label`` strict (settles at theta* itself) and wrapped
  (``modulo_period=True``: at theta* + 2 pi m), at the default tolerances (1e-5) and at
  rtol 1e-8 / atol 1e-6, with the stable share and the agreement of the two tolerances;
* ``sampling.ActiveLearner`` on wrapped labels with ``--budget`` labels, the model's periodic
  angle as sine and cosine (what the learner gives it) against the same model with a linear
  angle (``periodic={}``), scored on ``--test`` fresh uniform points.

The stick-slip friction oscillator of the same literature (belt speed 1.5, damping ratio 0.05,
static / dynamic friction 2, dynamic 0.5, v0 = 0.5; disp in [0.5, 2.5], vel in [-2, 0]; 500 s;
steady sliding or a stick-slip limit cycle): labels/s and the settled share at the same two
tolerances, ``--friction-points`` points.

For the pendulum a peer package (pybasin 0.2.0, JAX, float32; it needs Python >= 3.12 and is
not installed here) was measured on this machine, one core, at its tolerances (1e-8 / 1e-6):
1.5x faster than this project's wrapped labels at those tolerances before early exits and the
periodic inputs existed, with basin share 0.152 (bSTAB 0.152); on the friction oscillator (4,000
points) 587 points/s at its tolerances, against this project's 385 at the same tolerances and 469
at its own 1e-5 (basin share 0.3165, bSTAB 0.312).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import torch

import solvers
from sampling import ActiveLearner
from sampling.defaults import TRAIN_BATCH_SIZE, TRAIN_HIDDEN
from surrogate import StabilitySurrogate


def pendulum(alpha: float = 0.1, torque: float = 0.5, k: float = 1.0) -> solvers.ODESystem:
    """theta'' = -alpha theta' + torque - k sin(theta), its angle periodic."""
    th0 = math.asin(torque / k)

    def f(t, z):
        return torch.stack([z[:, 1], -alpha * z[:, 1] + torque - k * torch.sin(z[:, 0])], 1)

    return solvers.ODESystem(f, 2, [th0, 0.0], [th0 - math.pi, -10.0], [th0 + math.pi, 10.0],
                             periodic={0: 2 * math.pi}, name="damped driven pendulum")


def friction_oscillator(vd: float = 1.5, xi: float = 0.05, musd: float = 2.0, mud: float = 0.5,
                        v0: float = 0.5) -> solvers.ODESystem:
    """disp' = vel, vel' = -disp - 2 xi vel - friction, in the slip, transition and stick regimes."""

    def f(t, z):
        disp, vel = z[:, 0], z[:, 1]
        vrel = vel - vd
        ff = mud + mud * (musd - 1.0) * torch.exp(-vrel.abs() / v0)
        slip, trans = vrel.abs() > 1e-4, (disp + 2 * xi * vel).abs() > mud * musd
        acc = torch.where(slip, -disp - 2 * xi * vel - torch.tanh(50 * vrel) * ff,
                          torch.where(trans, -disp - 2 * xi * vel + mud * musd * torch.tanh(50 * ff), -(vel - vd)))
        return torch.stack([torch.where(slip | trans, vel, torch.full_like(vel, vd)), acc], 1)

    x0 = mud + mud * (musd - 1.0) * math.exp(-vd / v0)
    return solvers.ODESystem(f, 2, [x0, 0.0], [0.0, -2.5], [3.0, 0.5], name="friction oscillator")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=2000)
    ap.add_argument("--budget", type=int, default=5000)
    ap.add_argument("--test", type=int, default=5000)
    ap.add_argument("--horizon", type=float, default=1000.0)
    ap.add_argument("--friction-points", type=int, default=2000)
    ap.add_argument("--skip-learn", action="store_true")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    pend = pendulum()
    z = np.random.default_rng(0).uniform(pend.lower, pend.upper, (a.points, 2))
    rows, labels = [], {}
    for wrapped in (False, True):
        for rtol, atol in ((solvers.region.labels.LABEL_RTOL, solvers.region.labels.LABEL_ATOL), (1e-8, 1e-6)):
            t = time.perf_counter()
            y = solvers.label(pend, z, horizon=a.horizon, kind="roa", modulo_period=wrapped, rtol=rtol, atol=atol)
            s = time.perf_counter() - t
            labels[(wrapped, rtol)] = y
            rows.append({"labels": "wrapped" if wrapped else "strict", "rtol": rtol, "atol": atol,
                         "points_per_s": round(len(z) / s, 1), "stable_share": float(y.mean())})
    out = {"case": pend.name, "horizon_s": a.horizon, "points": a.points, "labelling": rows,
           "tolerance_agreement": {w: float((labels[(w == "wrapped", solvers.region.labels.LABEL_RTOL)]
                                             == labels[(w == "wrapped", 1e-8)]).mean()) for w in ("strict", "wrapped")}}
    print(f"{'labels':8} {'rtol':>7} {'atol':>7} {'points/s':>9} {'stable':>7}")
    for r in rows:
        print(f"{r['labels']:8} {r['rtol']:7.0e} {r['atol']:7.0e} {r['points_per_s']:9.1f} {r['stable_share']:7.3f}")
    fr = friction_oscillator()
    zf = np.random.default_rng(42).uniform([0.5, -2.0], [2.5, 0.0], (a.friction_points, 2))
    out["friction"] = []
    for rtol, atol in ((solvers.region.labels.LABEL_RTOL, solvers.region.labels.LABEL_ATOL), (1e-8, 1e-6)):
        t = time.perf_counter()
        y = solvers.label(fr, zf, horizon=500.0, kind="roa", rtol=rtol, atol=atol)
        s = time.perf_counter() - t
        out["friction"].append({"rtol": rtol, "atol": atol, "points_per_s": round(len(zf) / s, 1),
                                "settled_share": float(y.mean())})
        print(f"friction oscillator, rtol {rtol:.0e} / atol {atol:.0e}: {len(zf) / s:.1f} points/s, "
              f"settled share {y.mean():.4f}")
    if not a.skip_learn:
        zt = np.random.default_rng(1).uniform(pend.lower, pend.upper, (a.test, 2))
        yt = solvers.label(pend, zt, horizon=a.horizon, kind="roa", modulo_period=True)
        learned = []
        for name, per in (("sine and cosine", None), ("linear", {})):
            tmpl = StabilitySurrogate(pend, hidden=TRAIN_HIDDEN, batch_size=TRAIN_BATCH_SIZE, periodic=per,
                                      out_of_domain="ignore")
            learner = ActiveLearner(pend, tmpl, horizon=10.0, kind="roa", roa_horizon=a.horizon, n_val=1000,
                                    n_val_band=500, final_epochs=100, round_epochs=25,
                                    label_options={"modulo_period": True})
            t = time.perf_counter()
            model, hist = learner.run(label_budget=a.budget, batch_size=500)
            acc = float((model.predict(zt, threshold=0.5) == yt).mean())
            learned.append({"angle_input": name, "labels_used": hist.rounds[-1]["labels_used"],
                            "test_accuracy": acc, "seconds": round(time.perf_counter() - t, 1)})
            print(f"learned, angle as {name}: {acc:.2%} on {a.test} test points with "
                  f"{hist.rounds[-1]['labels_used']} labels ({learned[-1]['seconds']} s)")
        out["learned"] = learned
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
