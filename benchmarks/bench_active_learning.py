"""Active learning against uniform sampling on the seed case, plus query speed, in one run.

    python benchmarks/bench_active_learning.py [--budget 20000] [--batch-size 1000] [--seed 0]

Trains the surrogate by active learning with ``--budget`` labels and, with the same budget,
a surrogate on uniform random labels (the baseline); both are judged on fresh solver labels
(uniform points of the domain and a thin band around the boundary, built by bisection).
Prints, side by side:

* accuracy on uniform and band test points for both (goal: >= 99.5 % and >= 97 % for active
  learning);
* the labels active learning needed to reach the baseline's final validation band accuracy,
  as a fraction of the baseline's (goal: <= 1/5);
* query throughput of the ensemble on 1e6 points and single-point latency (goal: >= 1e6
  points/s, < 1 ms);
* wall time of the whole training (the ``roa train`` goal is < 10 min on 2 cores).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from sampling import ActiveLearner
from sampling.defaults import FINAL_EPOCHS, ROUND_EPOCHS, TRAIN_BATCH_SIZE, TRAIN_HIDDEN
from sampling.metrics import test_metrics
from solvers import lyapunov_ellipsoid, seed_system
from surrogate import StabilitySurrogate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--budget", type=int, default=20000)
    ap.add_argument("--batch-size", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--test-points", type=int, default=20000)
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = ap.parse_args()

    system = seed_system()
    ell = lyapunov_ellipsoid(system)
    # the settings of `roa train`
    template = StabilitySurrogate(system, hidden=TRAIN_HIDDEN, batch_size=TRAIN_BATCH_SIZE, seed=args.seed,
                                  out_of_domain="ignore")
    learner = ActiveLearner(system, template, seed=args.seed, ellipsoid=ell, baseline=True,
                            baseline_every=10**6, final_epochs=FINAL_EPOCHS,
                            round_epochs=ROUND_EPOCHS)  # baseline: final count only
    t = time.perf_counter()
    model, history = learner.run(label_budget=args.budget, batch_size=args.batch_size)
    t_al = time.perf_counter() - t

    # the baseline model at the full budget, for the test sets
    base = learner.new_model()
    base.set_params(epochs=FINAL_EPOCHS)  # as long a fit as the learner's final one
    n_base = history.baseline[-1]["labels_used"]
    rng = np.random.default_rng([args.seed, 99])
    bz = rng.uniform(system.lower, system.upper, size=(n_base, system.dim))
    by = learner.label_fn(bz)
    t = time.perf_counter()
    base.fit(bz, by)
    t_base_fit = time.perf_counter() - t

    rng = np.random.default_rng([args.seed, 10_000])
    tm_al = test_metrics(model, learner.label_fn, system.lower, system.upper, rng, n_uniform=args.test_points,
                         n_band=args.test_points // 10)
    rng = np.random.default_rng([args.seed, 10_000])  # the same test points for both
    tm_b = test_metrics(base, learner.label_fn, system.lower, system.upper, rng, n_uniform=args.test_points,
                        n_band=args.test_points // 10)

    target = history.baseline[-1]["val_band"]["accuracy"]
    rounds = history.rounds
    k = next((i for i, r in enumerate(rounds) if r["val_band"]["accuracy"] >= target), None)
    reach = None if k is None else rounds[k]["labels_used"]
    reach_interp = reach
    if k:  # linear interpolation between the last round below the target and the first above it
        (n0, a0), (n1, a1) = ((rounds[i]["labels_used"], rounds[i]["val_band"]["accuracy"]) for i in (k - 1, k))
        reach_interp = n0 + (target - a0) / (a1 - a0) * (n1 - n0) if a1 > a0 else n1
    base_labels = history.baseline[-1]["labels_used"]

    z = np.random.default_rng(1).uniform(system.lower, system.upper, size=(1_000_000, system.dim))
    model.stable_proba(z[:1000])
    t = time.perf_counter()
    model.stable_proba(z)
    qps = len(z) / (time.perf_counter() - t)
    lat = []
    for i in range(200):
        t = time.perf_counter()
        model.stable_proba(z[i])
        lat.append(time.perf_counter() - t)

    print(f"seed case, tlroa, T = 2.25 s, budget {args.budget}, batch {args.batch_size}, seed {args.seed}")
    print(f"{'':32s} {'active learning':>16s} {'uniform baseline':>17s}")
    for name, key in (("test accuracy, uniform [%]", "uniform"), ("test accuracy, band [%]", "band")):
        print(f"{name:32s} {100 * tm_al[key]['at_0.5']['accuracy']:16.2f} {100 * tm_b[key]['at_0.5']['accuracy']:17.2f}")
    for name, key in (("false-stable rate, uniform", "uniform"), ("false-stable rate, band", "band")):
        print(f"{name:32s} {tm_al[key]['at_0.5']['false_stable_rate']:16.4f} {tm_b[key]['at_0.5']['false_stable_rate']:17.4f}")
    print(f"{'validation band accuracy [%]':32s} {100 * history.rounds[-1]['val_band']['accuracy']:16.2f} {100 * target:17.2f}")
    if reach is None:
        print(f"active learning did not reach the baseline's final band accuracy ({100 * target:.2f} %)")
        ratio = None
    else:
        ratio = reach / base_labels
        print(f"labels to reach the baseline's final band accuracy: {reach} vs {base_labels} "
              f"= {ratio:.3f} of the baseline's (goal <= 0.2); crossing between rounds at "
              f"~{reach_interp:.0f} = {reach_interp / base_labels:.3f} (linear interpolation)")
    print(f"query: {qps:,.0f} points/s (goal >= 1,000,000); one point: median {1e3 * np.median(lat):.3f} ms (goal < 1 ms)")
    print(f"training wall time: active learning {t_al:.0f} s (incl. validation labels), baseline fit {t_base_fit:.0f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"active_learning": tm_al, "baseline": tm_b, "labels_ratio": ratio, "query_points_per_s": qps,
                       "single_point_ms": 1e3 * float(np.median(lat)), "seconds": t_al,
                       "history": history.to_dict()}, fh, indent=2)


if __name__ == "__main__":
    main()
