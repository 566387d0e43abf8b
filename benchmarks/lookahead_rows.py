"""The look ahead's cost per point against the rows of one ``lookahead_state`` call, one torch thread.

A look ahead is 20 RK4 steps of the plant, each a chain of element-wise operations on ``(batch,)``
rows; at d = 12 a step keeps some hundred such rows alive, and past a few thousand rows they no
longer stay in cache.  For each model given (default ``runs/seed``, ``runs/three_strings``,
``runs/five_strings``): microseconds per point of ``system.lookahead_state`` on ``--points`` uniform
points of the box, called on ``rows`` rows at a time, for each of ``--rows``, the best of
``--repeat`` passes; and the rows ``ODESystem.lookahead_rows`` chooses (what the surrogate's
queries use).

Run: ``python benchmarks/lookahead_rows.py [--models runs/seed ...] [--rows 1024,2048,4096,8192,16384]
[--points 65536] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout this script sits in

from sampling.systems import load_with_labeller  # noqa: E402


def cost(system, z: torch.Tensor, lookahead, rows: int, repeat: int) -> float:
    """Best-of-``repeat`` microseconds per point of the look ahead on ``z``, ``rows`` rows a call."""
    system.lookahead_state(z[:rows], *lookahead)  # warm
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        for i in range(0, len(z), rows):
            system.lookahead_state(z[i:i + rows], *lookahead)
        best = min(best, time.perf_counter() - t)
    return best / len(z) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["runs/seed", "runs/three_strings", "runs/five_strings"])
    ap.add_argument("--rows", default="1024,2048,4096,8192,16384")
    ap.add_argument("--points", type=int, default=65536)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    sizes = [int(v) for v in args.rows.split(",")]
    print("| model (state dimension) | " + " | ".join(f"{r:,} rows" for r in sizes) + " | chosen |")
    print("|---|" + "---:|" * (len(sizes) + 1))
    for m in args.models:
        p = Path(m)
        model = load_with_labeller(p / "model.pt" if p.is_dir() else p)
        system, la = model.system, model.lookahead_
        if la is None:
            print(f"| {m} | (no look ahead) |")
            continue
        rng = np.random.default_rng(0)
        z = torch.as_tensor(rng.uniform(model.lower_, model.upper_, (args.points, model.n_features_in_)))
        us = [cost(system, z, la, r, args.repeat) for r in sizes]
        print(f"| {m} ({system.state_dim}) | " + " | ".join(f"{u:.1f} us" for u in us)
              + f" | {system.lookahead_rows:,} |", flush=True)
    print(f"\ntorch {torch.__version__}, 1 thread; {args.points:,} uniform points; best of {args.repeat}")


if __name__ == "__main__":
    main()
