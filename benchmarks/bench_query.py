"""Query throughput of the models `roa train` writes, against the solver they replace, one torch thread.

For each model given (default ``runs/seed``, ``runs/three_strings``, ``runs/five_strings``), in one
run on one thread:

* answers/s of ``predict`` (the answer at the model's threshold) on uniform points of the box and
  on band points (within +-2 % of the domain of the boundary, found by the solver as ``roa train``'s
  test band is: around ``--crossings`` distinct crossings whose stable ends come from uniform draws
  and from fresh reverse-time runs, the whole boundary), with the screen (this commit's path: the screen where it is sure, the look-ahead model
  elsewhere) and without it (``screen=False``: the model alone, the path of the commits before the
  screen, on the same model file);
* each stage's share of those points: the screens, the model, and with ``--verify`` the solver; and
  how many of the look ahead's RK4 steps the network that answered read (0: the plain screen);
* whether the two paths give the same answers, and the accuracy of each on the band's solver labels;
* the solver's labels/s on ``--labels`` uniform points with the default engine and, warm, the
  compiled one (``--compiled``);
* ``roa query`` end to end on ``--points`` uniform points (a fresh process: start, load, answer,
  write the ``.npy``).

Several models of one case (e.g. those of two commits) are rows side by side, each named by its path.

Run: ``python benchmarks/bench_query.py [--models runs/seed runs/three_strings ...] [--points 1000000]
[--band 2000] [--crossings 500] [--labels 3000] [--compiled 2000]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
#: Points on which the two paths' answers are compared.
CHECK = 100_000
sys.path.insert(0, str(ROOT))  # the checkout this script sits in

from sampling.evaluation import band_test_set, reverse_time_ends  # noqa: E402
from sampling.systems import labeller_for_model, load_with_labeller  # noqa: E402


def rate(fn, z, repeat: int = 2) -> float:
    """Best-of-``repeat`` throughput of ``fn(z)`` [points/s] after one warm-up call on a slice."""
    fn(z[: min(len(z), 2000)])
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn(z)
        best = min(best, time.perf_counter() - t)
    return len(z) / best


def solver_rate(model, system, z, engine: str | None) -> float:
    """labels/s of the model's own labelling on ``z`` (warm: a first call on a few points first)."""
    if engine is not None:  # the engine is the plant system's
        from solvers import PlantSystem

        system = PlantSystem(system.case, engine=engine)
    fn = labeller_for_model(model, system)
    fn(z[:64])
    t = time.perf_counter()
    fn(z)
    return len(z) / (time.perf_counter() - t)


def query_end_to_end(path: Path, z: np.ndarray) -> float:
    """Seconds of ``roa query MODEL points.npy --out answers.npy`` in a fresh process, one torch thread."""
    with tempfile.TemporaryDirectory() as tmp:
        pts, out = Path(tmp) / "points.npy", Path(tmp) / "answers.npy"
        np.save(pts, z)
        env = {**os.environ, "OMP_NUM_THREADS": "1"}
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "sampling.cli", "query", str(path), str(pts), "--out", str(out)],
                       check=True, cwd=ROOT, env=env, capture_output=True)
        seconds = time.perf_counter() - t
        if np.load(out).shape[0] != len(z):
            raise RuntimeError("roa query wrote the wrong number of rows")
    return seconds


def bench(path: Path, args) -> dict:
    model = load_with_labeller(path)
    system = model.system
    rng = np.random.default_rng(args.seed)
    uni = rng.uniform(model.lower_, model.upper_, (args.points, model.n_features_in_))
    ends = reverse_time_ends(system, model.label_fn_.options["ellipsoid"], system.case.horizon, args.crossings, rng)
    band = band_test_set(model.label_fn_, model.lower_, model.upper_, args.band, rng, stable=ends,
                         crossings=args.crossings)
    zb = np.tile(band.z, (max(1, args.points // 10 // len(band.z)), 1))  # enough band points to time
    row = {"case": system.name, "dim": system.dim, "screen": model.screen_ is not None, "path": str(path)}
    for name, z in (("uniform", uni), ("band", zb)):
        row[f"{name}_screen"] = rate(model.predict, z)
        row[f"{name}_model"] = rate(lambda zz: model.stable_proba(zz, screen=False) >= model.threshold_,
                                    z[: max(2000, len(z) // 10)])
        ans = model.answer(z[:200_000])
        row[f"{name}_stages"] = {k: v / len(ans.stage) for k, v in ans.counts().items()}
        steps, count = np.unique(ans.steps, return_counts=True)  # the look-ahead steps each answer read
        row[f"{name}_steps"] = {int(k): c / len(ans.stage) for k, c in zip(steps, count)}
        zc = uni[:CHECK] if name == "uniform" else band.z
        row[f"{name}_same"] = int((model.predict(zc) != (model.stable_proba(zc, screen=False) >= model.threshold_)).sum())
    v = model.answer(band.z, verify=True) if args.verify else None
    row["band_verified_sent"] = None if v is None else v.counts()["solver"] / len(band.z)
    row["band_acc_screen"] = float((model.predict(band.z) == band.y).mean())
    row["band_acc_model"] = float(((model.stable_proba(band.z, screen=False) >= model.threshold_) == band.y).mean())
    row["labels_default"] = solver_rate(model, system, uni[: args.labels], None)
    row["labels_compiled"] = solver_rate(model, system, uni[: args.compiled], "compiled") if args.compiled else None
    row["query_s"] = query_end_to_end(path, uni)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["runs/seed", "runs/three_strings", "runs/five_strings"],
                    help="roa train output directories (or model files)")
    ap.add_argument("--points", type=int, default=1_000_000, help="uniform query points (and a tenth as many band)")
    ap.add_argument("--band", type=int, default=2000, help="distinct band points, labelled by the solver")
    ap.add_argument("--crossings", type=int, default=500, help="distinct crossings the band spreads around")
    ap.add_argument("--labels", type=int, default=3000, help="points labelled by the default engine")
    ap.add_argument("--compiled", type=int, default=0, help="points labelled by the compiled engine, warm (0: skip)")
    ap.add_argument("--verify", action="store_true", help="also the share of band points verified answers send")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = []
    for m in args.models:
        p = Path(m)
        rows.append(bench(p / "model.pt" if p.is_dir() else p, args))
        print(rows[-1], flush=True)
    print(f"\ntorch {torch.__version__}, 1 thread, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}; "
          f"{args.points:,} uniform points; band: {args.band} solver-found points around {args.crossings} crossings, repeated")
    cols = [r["case"] + f" (d = {r['dim']}), `{r['path']}`" for r in rows]
    print("| | " + " | ".join(cols) + " |\n|---|" + "---:|" * len(rows))

    def line(label, fmt):
        print(f"| {label} | " + " | ".join(fmt(r) for r in rows) + " |")

    line("uniform answers/s, screen then model", lambda r: f"{r['uniform_screen']:,.0f}")
    line("uniform answers/s, model alone (before)", lambda r: f"{r['uniform_model']:,.0f}")
    line("band answers/s, screen then model", lambda r: f"{r['band_screen']:,.0f}")
    line("band answers/s, model alone (before)", lambda r: f"{r['band_model']:,.0f}")
    line("uniform: answered by the screens", lambda r: f"{100 * r['uniform_stages']['screen']:.2f} %")
    line("band: answered by the screens", lambda r: f"{100 * r['band_stages']['screen']:.2f} %")
    for name in ("uniform", "band"):
        line(f"{name}: answered after 0 / ... look-ahead steps",
             lambda r: " / ".join(f"{k}: {100 * v:.1f} %" for k, v in sorted(r[f"{name}_steps"].items())))
    if args.verify:
        line("band: sent to the solver (verified)", lambda r: f"{100 * r['band_verified_sent']:.2f} %")
    line(f"answers unlike the model's, of {CHECK:,} uniform / {args.band:,} band",
         lambda r: f"{r['uniform_same']} / {r['band_same']}")
    line("band accuracy, screen then model / alone",
         lambda r: f"{100 * r['band_acc_screen']:.2f} / {100 * r['band_acc_model']:.2f} %")
    line("solver labels/s, default engine", lambda r: f"{r['labels_default']:,.0f}")
    if args.compiled:
        line("solver labels/s, compiled engine (warm)", lambda r: f"{r['labels_compiled']:,.0f}")
    line("uniform answers / default engine's labels", lambda r: f"{r['uniform_screen'] / r['labels_default']:,.0f}x")
    if args.compiled:
        line("uniform answers / compiled engine's labels",
             lambda r: f"{r['uniform_screen'] / r['labels_compiled']:,.0f}x")
    line(f"roa query on {args.points:,} points, end to end", lambda r: f"{r['query_s']:.1f} s")


if __name__ == "__main__":
    main()
