"""A saved model scored on the test sets ``roa train`` builds: fresh uniform points and a band around
:data:`~sampling.evaluation.BAND_CROSSINGS` distinct crossings, whose stable ends come from uniform
draws and from fresh reverse-time runs (the whole stable set).

For models trained before the bands had those crossings (their own ``metrics.json`` test band
spread around a few dozen at d = 12): the same test sets, from the same seed, as a run of today's
``roa train`` with that seed scores its own model on.

Run: ``python benchmarks/broad_band.py MODEL.pt [MODEL.pt ...] [--seed 0] [--crossings 1000]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout this script sits in

from sampling.evaluation import BAND_CROSSINGS, reverse_time_ends  # noqa: E402
from sampling.metrics import test_metrics  # noqa: E402
from sampling.systems import load_with_labeller  # noqa: E402
from sampling.training import TEST_POINTS  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="+", type=Path)
    ap.add_argument("--seed", type=int, default=0, help="the roa train seed whose test sets to rebuild")
    ap.add_argument("--crossings", type=int, default=BAND_CROSSINGS)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print("| model | crossings | band at 0.5 | false-stable at the threshold (band) | verified right (band) "
          "| band sent | uniform at 0.5 | uniform sent |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for path in args.models:
        model = load_with_labeller(path)
        system = model.system
        horizon = system.case.horizon  # the TLRoA horizon of roa train's reverse-time runs
        rng = np.random.default_rng([args.seed, 10_000])  # as train_system draws its test sets
        t = time.perf_counter()
        stable = reverse_time_ends(system, model.label_fn_.options["ellipsoid"], horizon, args.crossings, rng)
        tm = test_metrics(model, model.label_fn_, system.lower, system.upper, rng, n_uniform=TEST_POINTS,
                          n_band=max(200, TEST_POINTS // 10), crossings=args.crossings, stable=stable)
        b, u = tm["band"], tm["uniform"]
        bt, bv, uv = b.get("at_threshold", {}), b.get("verified", {}), u.get("verified", {})
        fs = (f"{bt['n_false_stable']} of {bt['n_unstable']} ({100 * bt['false_stable_rate']:.2f} %)" if bt else "-")
        print(f"| {path} | {b['crossings']} | {100 * b['at_0.5']['accuracy']:.2f} % | {fs} | "
              f"{100 * bv.get('accuracy', float('nan')):.2f} % | {100 * bv.get('fraction_verified', float('nan')):.1f} % | "
              f"{100 * u['at_0.5']['accuracy']:.3f} % | {100 * uv.get('fraction_verified', float('nan')):.2f} % |",
              flush=True)
        print(json.dumps({"model": str(path), "seconds": round(time.perf_counter() - t, 1), "band": b}),
              file=sys.stderr)


if __name__ == "__main__":
    main()
