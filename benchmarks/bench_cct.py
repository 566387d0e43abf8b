"""Critical clearing time of the seed fault: ground truth, surrogate estimate, guided confirmation.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_cct.py [--budget 3000] [--loop 6]

Side by side in one run: the ground-truth scan (10 ms grid, edges to 0.1 ms), the surrogate
estimate of a post-fault surrogate trained with a modest budget (cached under runs/bench_cct/),
the batched scan against a loop of single simulations (on ``--loop`` of the grid's clearing
times, extrapolated per simulation), and the surrogate-guided confirmation over fault-on
variants sharing the post-fault plant (retained voltages with iq at 1 pu, FRT gains).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sampling.cct import estimate_cct, fault_on_samples, guided_clearing, train_post_fault  # noqa: E402
from solvers.clearing import clearing_outcomes, clearing_windows  # noqa: E402
from solvers.faults import FaultScenario, fault_scenario, seed_fault_case  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=int, default=3000)
    ap.add_argument("--loop", type=int, default=6)
    ap.add_argument("--t-max", type=float, default=1.2)
    ap.add_argument("--out", default="runs/bench_cct")
    a = ap.parse_args()
    torch.set_num_threads(1)
    ms = 1e3
    sc = fault_scenario(seed_fault_case())
    t0 = time.perf_counter()
    truth = clearing_windows(sc, a.t_max, 0.01)
    t_truth = time.perf_counter() - t0
    print(truth.summary())
    print(f"ground truth scan: {t_truth:.1f} s")

    # batched vs a loop of single simulations (same clearing times, same outcomes)
    sub = truth.t_clear[np.linspace(0, len(truth.t_clear) - 1, a.loop).astype(int)]
    t0 = time.perf_counter()
    loop = np.array([clearing_outcomes(sc, [tc]).stable[0] for tc in sub])
    per_single = (time.perf_counter() - t0) / len(sub)
    t0 = time.perf_counter()
    batched = clearing_outcomes(sc, truth.t_clear).stable
    t_batch = time.perf_counter() - t0
    same = np.array_equal(loop, batched[np.searchsorted(truth.t_clear, sub)])
    print(f"batched grid ({len(truth.t_clear)} clearing times): {t_batch:.1f} s; loop of single simulations: "
          f"{per_single:.2f} s each -> {per_single * len(truth.t_clear):.0f} s; ratio "
          f"{per_single * len(truth.t_clear) / t_batch:.0f}x; same outcomes: {same}")

    out = Path(a.out)
    mp = out / "model.pt"
    if mp.exists():
        from surrogate import StabilitySurrogate

        model = StabilitySurrogate.load(mp, system=sc.post_fault)
    else:
        t0 = time.perf_counter()
        model, _, _ = train_post_fault(sc, out, budget=a.budget, batch_size=500, final_epochs=100)
        print(f"trained the post-fault surrogate on {a.budget} labels in {time.perf_counter() - t0:.0f} s")
    samples = fault_on_samples(sc, a.t_max)
    est = estimate_cct(model, sc, a.t_max, samples=samples)
    print(est.summary())
    err = None if (est.cct is None or truth.cct is None) else (est.cct - truth.cct) * ms
    print(f"surrogate CCT error: {err} ms; windows {len(est.windows)} of {len(truth.windows)}")
    print(f"speed: estimate {est.seconds * ms:.1f} ms ({t_truth / est.seconds:.0f}x the scan); with the fault-on run "
          f"({samples.seconds * ms:.0f} ms) {t_truth / (est.seconds + samples.seconds):.0f}x")

    # guided confirmation over variants sharing the post-fault plant (fault-on id = 0: K (1 - v) >= 1)
    sims, threshold_v = [], None
    for v, k in [(0.0, 2.0), (0.1, 2.0), (0.2, 2.0), (0.3, 2.0), (0.4, 2.0), (0.5, 2.0), (0.2, 5.0), (0.6, 5.0),
                 (0.7, 5.0), (0.8, 5.0)]:
        var = fault_scenario(seed_fault_case(v, k))
        vs = FaultScenario(var.fault_on, sc.post_fault, var.start, sc.ellipsoid, var.transfer, name=f"v={v},K={k}")
        e = estimate_cct(model, vs, a.t_max)
        g = guided_clearing(vs, e)
        sims.append(g.n_simulations)
        if g.cct is None and threshold_v is None:
            threshold_v = v
        print(f"v = {v:.1f}, K = {k:g}: estimate {e.cct}, confirmed CCT {g.cct} with {g.n_simulations} simulations")
    print(f"guided confirmation: {np.mean(sims):.1f} simulations on average; no CCT up to t_max from v = {threshold_v}")


if __name__ == "__main__":
    main()
