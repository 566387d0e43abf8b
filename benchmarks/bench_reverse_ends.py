"""Reverse-time ends at ``CANDIDATE_RTOL`` against 1e-8, side by side.

``roa train`` takes the farthest in-box states of fresh reverse-time runs
(:func:`sampling.evaluation.reverse_time_ends`) as the stable ends of its bands and as candidates of
its acquisition pool, at 1e-8, and as the stable ends of the bands its screens are distilled on
(labelled by the model) at :data:`sampling.evaluation.CANDIDATE_RTOL`.  For each system: the seconds
of ``--runs`` runs (the pool's 1,000) at 1e-8 and at ``CANDIDATE_RTOL``, alternating, the best of
``--repeat``; whether both give as many ends (one per run with a state in the box, in the order of
the runs, so that the rows then pair run for run); and how far the states move, as a share of the
box's width in each coordinate.

Run: ``OMP_NUM_THREADS=1 python benchmarks/bench_reverse_ends.py [--cases seed ...] [--runs 1000]
[--repeat 2]``.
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

from sampling.evaluation import CANDIDATE_RTOL, reverse_time_ends  # noqa: E402
from sampling.systems import system_for_case  # noqa: E402
from solvers.case_files import resolve_case  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=["seed"])
    ap.add_argument("--systems", nargs="+", default=["pre-fault", "post-fault"])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(1)
    print(f"{'case':24} {'system':10} {'1e-8 [s]':>9} {f'{CANDIDATE_RTOL:g} [s]':>9} {'ratio':>6} {'ends':>5} "
          f"{'as many':>9} {'largest move / box width':>25}")
    for spec in a.cases:
        case = resolve_case(spec)
        for which in a.systems:
            if which == "post-fault" and case.fault is None:
                print(f"{spec:24} {which:10} (the case has no fault)")
                continue
            system, ell = system_for_case(case, which)
            best = {1e-8: np.inf, CANDIDATE_RTOL: np.inf}
            ends = {}
            for _ in range(a.repeat):
                for rtol in best:
                    t = time.perf_counter()
                    ends[rtol] = reverse_time_ends(system, ell, case.horizon, a.runs, np.random.default_rng(0),
                                                   rtol=rtol)
                    best[rtol] = min(best[rtol], time.perf_counter() - t)
            tight, loose = ends[1e-8], ends[CANDIDATE_RTOL]
            same = tight.shape == loose.shape
            move = float((np.abs(loose - tight) / (system.upper - system.lower)).max()) if same else float("nan")
            print(f"{spec:24} {which:10} {best[1e-8]:9.2f} {best[CANDIDATE_RTOL]:9.2f} {best[1e-8] / best[CANDIDATE_RTOL]:5.2f}x "
                  f"{len(tight):5d} {str(same):>9} {move:25.2e}")


if __name__ == "__main__":
    main()
