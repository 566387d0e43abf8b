"""The look ahead compiled: ``torch.compile`` of its RK4 step on rows against the eager ``lookahead_state``.

The surrogate's look ahead (20 RK4 steps of 15 ms) is what a query near the boundary pays for.
Eagerly each step is a chain of element-wise operations, so a small call costs its operations'
overhead and a large one their passes over memory.  Here one RK4 step is written on rows
(:class:`solvers.plant.compiled.RowsPlantRHS`, the compiled engine's form: one ``(batch,)`` tensor per
state component, every coefficient a Python number) and compiled by ``torch.compile`` (inductor,
C++); the look ahead calls it 20 times.  For each model given (default ``runs/seed``,
``runs/three_strings``, ``runs/five_strings``), one torch thread: the compile time, and microseconds
per point and milliseconds per 20-step call of both forms at each of ``--rows`` rows a call, with the
largest difference of their end states (they are the same arithmetic in another order).

``--steps-per-call 20`` compiles all 20 steps as one graph instead (one call per look ahead).

Run: ``python benchmarks/lookahead_compiled.py [--models runs/seed ...] [--rows 100,2048,16384]
[--steps-per-call 1]``.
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
from solvers.plant.compiled import RowsPlantRHS  # noqa: E402
from solvers.plant.fused import FusedPlantRHS  # noqa: E402


def rk4_rows(rhs: RowsPlantRHS, steps: int):
    """``steps`` classical RK4 steps of size ``h`` on state rows ``X`` ``(dim, batch)``."""
    def run(X: torch.Tensor, h: float) -> torch.Tensor:
        x = list(X.unbind(0))
        for _ in range(steps):
            k1 = rhs(None, x)
            k2 = rhs(None, [a + (0.5 * h) * b for a, b in zip(x, k1)])
            k3 = rhs(None, [a + (0.5 * h) * b for a, b in zip(x, k2)])
            k4 = rhs(None, [a + h * b for a, b in zip(x, k3)])
            x = [a + (h / 6.0) * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]
        return torch.stack(x, 0)
    return run


def timed(fn, repeat: int = 3) -> float:
    """Best-of-``repeat`` seconds of ``fn()``."""
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--models", nargs="+", default=["runs/seed", "runs/three_strings", "runs/five_strings"])
    ap.add_argument("--rows", default="100,2048,16384")
    ap.add_argument("--steps-per-call", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows_list = [int(r) for r in args.rows.split(",")]
    print("| model | d | rows a call | eager us/pt (ms/call) | compiled us/pt (ms/call) | eager / compiled | "
          "compile [s] | largest difference |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for path in args.models:
        model = load_with_labeller(Path(path) / "model.pt")
        system, (duration, steps) = model.system, model.lookahead_
        spc = args.steps_per_call
        if steps % spc:
            raise SystemExit(f"--steps-per-call {spc} does not divide the look ahead's {steps} steps")
        n = max(rows_list) * 2
        z = torch.as_tensor(np.random.default_rng(0).uniform(model.lower_, model.upper_, (n, system.dim)))
        zero = torch.zeros(n, dtype=torch.float64)
        x0 = system.to_state(z, zero, zero.long())
        step = torch.compile(rk4_rows(RowsPlantRHS(FusedPlantRHS(system)), spc), dynamic=True)
        h = duration / steps

        def compiled(rows: int, count: int) -> torch.Tensor:
            out = []
            for i in range(0, count, rows):
                X = x0[i:i + rows].t().contiguous()
                for _ in range(steps // spc):
                    X = step(X, h)
                out.append(X.t())
            return torch.cat(out)

        t = time.perf_counter()
        try:
            compiled(rows_list[0], rows_list[0])
        except Exception as exc:  # inductor needs a C compiler, and may fail on a large graph
            print(f"| {path} | {system.dim} | - | - | did not compile: {type(exc).__name__} | - | - | - |")
            continue
        compile_s = time.perf_counter() - t
        for rows in rows_list:
            count = rows * max(1, 4096 // rows)
            calls = count / rows
            got = compiled(rows, count)
            ref = torch.cat([system.lookahead_state(z[i:i + rows], duration, steps) for i in range(0, count, rows)])
            te = timed(lambda: [system.lookahead_state(z[i:i + rows], duration, steps) for i in range(0, count, rows)])
            tc = timed(lambda: compiled(rows, count))
            print(f"| {path} | {system.dim} | {rows:,} | {te / count * 1e6:.2f} ({te / calls * 1e3:.2f}) | "
                  f"{tc / count * 1e6:.2f} ({tc / calls * 1e3:.2f}) | {te / tc:.1f}x | {compile_s:.1f} | "
                  f"{float((got - ref).abs().max()):.1e} |", flush=True)


if __name__ == "__main__":
    main()
