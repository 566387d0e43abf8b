"""Query throughput of `StabilitySurrogate` against the loops a user would otherwise write.

Fits a default surrogate on a synthetic 4-D problem (a smooth, non-convex stable set in the box
[-1, 1]^4, labels from a formula) and prints, in one table:

* batch throughput of ``predict_proba`` on 1e6 points (the whole ensemble);
* median latency of a single-point ``predict_proba``;

each also on one thread (more robust when other processes share the cores), and next to the
same query done by a naive per-member loop of ``torch.nn.Sequential`` members
(float32, ``inference_mode``, one forward per member, then the mean) and by scikit-learn's
``MLPClassifier.predict_proba`` with the same layer sizes, times the number of members.  The
ratio column is how many times faster the surrogate is.  Numbers are printed, not asserted.

Run: ``python benchmarks/bench_query.py [--points 1000000] [--train 5000]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the checkout this script sits in

from surrogate import StabilitySurrogate  # noqa: E402


def stable_set(z: np.ndarray) -> np.ndarray:
    """A smooth, non-convex 4-D test region (about 43 % of the box)."""
    q = (
        (z[:, 0] - 0.2) ** 2
        + z[:, 1] ** 2
        + 0.5 * z[:, 2] ** 2
        + 0.8 * z[:, 3] ** 2
        + 0.4 * np.sin(2 * z[:, 0] + z[:, 1])
        + 0.3 * z[:, 2] * z[:, 3]
    )
    return q < 1.0


def rate(fn, z, repeat: int = 3) -> float:
    """Best-of-``repeat`` throughput of ``fn(z)`` [points/s]."""
    fn(z[:1000])
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn(z)
        best = min(best, time.perf_counter() - t)
    return len(z) / best


def latency(fn, point, n: int = 2000) -> float:
    """Median latency of ``fn(point)`` [s]."""
    for _ in range(50):
        fn(point)
    times = np.empty(n)
    for i in range(n):
        t = time.perf_counter()
        fn(point)
        times[i] = time.perf_counter() - t
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1_000_000, help="batch size of the throughput test")
    ap.add_argument("--train", type=int, default=5000, help="training labels")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    rng = np.random.default_rng(args.seed)
    dim = 4
    lower, upper = -np.ones(dim), np.ones(dim)
    z_train = rng.uniform(lower, upper, (args.train, dim))
    model = StabilitySurrogate(lower=lower, upper=upper, seed=args.seed)
    t = time.perf_counter()
    model.fit(z_train, stable_set(z_train))
    fit_s = time.perf_counter() - t
    z_test = rng.uniform(lower, upper, (200_000, dim))
    acc = model.score(z_test, stable_set(z_test))
    z = rng.uniform(lower, upper, (args.points, dim))
    point = z[0].copy()

    # Baseline 1: the same members as plain torch Sequentials, one forward each.
    seqs = [model.members_.member(i).eval() for i in range(model.n_members)]
    center = torch.as_tensor((upper + lower) / 2)
    half = torch.as_tensor((upper - lower) / 2)

    def loop_torch(zz):
        x = ((torch.as_tensor(zz, dtype=torch.float64) - center) / half).to(torch.float32)
        if x.ndim == 1:
            x = x[None]
        with torch.inference_mode():
            return torch.stack([torch.sigmoid(s(x)[:, 0]) for s in seqs]).mean(0).numpy()

    p_fast = model.predict_proba(z[:10_000])
    p_loop = loop_torch(z[:10_000])
    agree = float(np.max(np.abs(p_fast - p_loop)))

    # Baseline 2: scikit-learn MLPClassifier of the same size, times n_members.
    from sklearn.neural_network import MLPClassifier

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sk = MLPClassifier(hidden_layer_sizes=model.hidden, activation="relu", max_iter=5, random_state=0)
        sk.fit(z_train, stable_set(z_train))

    def loop_sklearn(zz):
        zz = np.atleast_2d(zz)
        return np.mean([sk.predict_proba(zz)[:, 1] for _ in range(model.n_members)], axis=0)

    n_sk = min(args.points, 200_000)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    one_thread = ("  the same, 1 thread", rate(model.predict_proba, z), latency(model.predict_proba, point))
    torch.set_num_threads(threads)
    rows = [
        ("StabilitySurrogate.predict_proba", rate(model.predict_proba, z), latency(model.predict_proba, point)),
        one_thread,
        ("per-member torch loop", rate(loop_torch, z), latency(loop_torch, point)),
        (f"sklearn MLPClassifier x{model.n_members} (relu)", rate(loop_sklearn, z[:n_sk]), latency(loop_sklearn, point)),
    ]
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, {os.cpu_count()} CPUs "
        f"(load average {os.getloadavg()[0]:.1f}: other processes slow every row); "
        f"ensemble {model.n_members} x {model.hidden} {model.activation}; "
        f"fit {args.train} labels in {fit_s:.2f} s; accuracy {acc:.4f} on 200k fresh points; "
        f"max |p_fast - p_loop| = {agree:.1e}"
    )
    print(f"batch of {args.points:,} points (sklearn on {n_sk:,}); single point: median of 2000 calls\n")
    head = f"{'method':<42}{'points/s':>14}{'ratio':>8}{'1-point [us]':>15}{'ratio':>8}"
    print(head)
    print("-" * len(head))
    base_rate, base_lat = rows[0][1], rows[0][2]
    for name, r, lat in rows:
        print(f"{name:<42}{r:>14,.0f}{base_rate / r:>8.1f}{lat * 1e6:>15.1f}{lat / base_lat:>8.1f}")
    print("\nratio = how many times faster StabilitySurrogate is than that row")


if __name__ == "__main__":
    main()
