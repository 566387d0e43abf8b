"""The cost of one batched Runge-Kutta step of a basin problem, eager against compiled.

    python benchmarks/step_cost.py cases/basins/friction.py [--rows 4000] [--method dopri5] [--repeats 200]

One step of the problem's right-hand side with the method's stages (``solvers.ode.tableaux.rk_step``)
on ``--rows`` points drawn from its sample box, one torch thread: eagerly, and compiled whole with
``torch.compile(dynamic=True)`` (its compile time given), with the two results' largest difference.
What a compiled generic step could save, before the integrator's own per-step work.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import solvers  # noqa: E402
from solvers.ode.tableaux import METHODS, rk_step  # noqa: E402


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problem")
    ap.add_argument("--rows", type=int, default=4000)
    ap.add_argument("--method", default="dopri5", choices=sorted(m for m in METHODS if METHODS[m].adaptive))
    ap.add_argument("--repeats", type=int, default=200)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    problem = solvers.load_problem(a.problem)
    system, tab = problem.system, METHODS[a.method]
    z = torch.as_tensor(problem.sample(a.rows, 7))
    t = torch.zeros(a.rows, dtype=torch.float64)
    h = torch.full((a.rows,), 0.01, dtype=torch.float64)
    stage = torch.zeros(a.rows, dtype=torch.long)

    def f(tt, x):
        return system.rhs(tt, x, stage)

    def step(tt, x, hh, k1):
        return rk_step(tab, f, tt, x, hh, k1)

    k1 = f(t, z)

    def per_step(fn) -> float:
        for _ in range(3):
            fn(t, z, h, k1)
        t0 = time.perf_counter()
        for _ in range(a.repeats):
            fn(t, z, h, k1)
        return (time.perf_counter() - t0) / a.repeats * 1e3

    eager = per_step(step)
    t0 = time.perf_counter()
    compiled = torch.compile(step, dynamic=True)
    compiled(t, z, h, k1)
    compile_s = time.perf_counter() - t0
    fused = per_step(compiled)
    want, got = step(t, z, h, k1)[0], compiled(t, z, h, k1)[0]
    out = {"problem": a.problem, "rows": a.rows, "method": a.method, "eager_ms": eager, "compiled_ms": fused,
           "compile_s": compile_s, "max_difference": float((want - got).abs().max())}
    print(f"{problem.system.name}, {a.method}, {a.rows} rows: eager {eager:.3f} ms a step, compiled {fused:.3f} ms "
          f"({eager / fused:.2f}x; {compile_s:.1f} s to compile), largest difference {out['max_difference']:.1e}")
    return out


if __name__ == "__main__":
    main()
