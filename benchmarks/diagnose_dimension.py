"""What limits the surrogate near the boundary at higher dimension: data, model, or the boundary?

    python benchmarks/diagnose_dimension.py [--case cases/three_strings.toml] [--uniform 20000]
        [--band 20000] [--band-width 0.03] [--band-seeds 100000] [--test-band 1000] [--seed 0]
        [--json out.json]

On the plant of ``--case`` (all its equivalents, as ``roa train --case`` builds it), with fresh
solver labels (``solvers.label_details``, the defaults of ``roa train``):

* the test band: as the learner's validation band (``sampling.band_test_set``, half-width 2 % of
  the domain), and how many of its points lie on the side of the bisected crossing they were
  spread from (how smooth the boundary is at the band's scale);
* training data: ``--uniform`` uniform points, plus ``--band`` points of a band of half-width
  ``--band-width`` built the same way from ``--band-seeds`` other uniform points (ideal
  near-boundary data: its distinct crossings, one per stable seed point at most, and its cost in
  simulations are printed);
* band accuracy of the surrogate as ``roa train`` configures it (one cold fit of 60 epochs, 5
  members of 48x48x48) on uniform data alone and on uniform + band data, with its accuracy on
  its own band training points (the generalisation gap), and of k-nearest-neighbour classifiers
  (k = 1, 5) on the same data; on uniform + band data also with the networks reading each point
  as the plant's state after ``sampling.defaults.LOOKAHEAD`` (``StabilitySurrogate``'s ``lookahead``);
* when stable trajectories enter the initial region: if none enters late in the horizon (after
  0.75 T), the time limit binds nowhere and the time-limited region is the region of attraction
  inside the domain (a time-to-region target then says little about the boundary);
* for a plant of n converters: the share of band points whose label is the AND of the n labels of
  one converter perturbed alone (the others at the equilibrium): how separable the plant is.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from sampling import band_test_set, uniform_points
from sampling.defaults import LOOKAHEAD, TRAIN_BATCH_SIZE, TRAIN_HIDDEN
from solvers import PlantSystem, label_details, lyapunov_ellipsoid, resolve_case
from surrogate import StabilitySurrogate

ROOT = Path(__file__).resolve().parents[1]


def _band_side_share(label_fn, lower, upper, pairs: int, rng, width: float = 0.02, points: int = 21) -> float:
    """Share of points spread along bisected segments that lie on their crossing's side."""
    from sampling import bisect_boundary

    zs = uniform_points(lower, upper, max(4000, 40 * pairs), rng)
    ys = np.asarray(label_fn(zs), bool)
    st, un = zs[ys], zs[~ys]
    scale = upper - lower
    j = torch.cdist(torch.as_tensor((st - lower) / scale), torch.as_tensor((un - lower) / scale)).argmin(1).numpy()
    pick = rng.choice(len(st), size=min(pairs, len(st)), replace=False)
    a, b = bisect_boundary(label_fn, st[pick], un[j[pick]], steps=14)
    mid, direc = 0.5 * (a + b), (b - a) / scale
    direc /= np.linalg.norm(direc, axis=1, keepdims=True)
    ts = np.linspace(-width, width, points)
    z = (mid[:, None, :] + ts[None, :, None] * direc[:, None, :] * scale).reshape(-1, lower.size)
    y = np.asarray(label_fn(np.clip(z, lower, upper)), bool).reshape(len(pick), points)
    return float((y == (ts < 0)[None, :]).mean())


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default=str(ROOT / "cases" / "three_strings.toml"))
    ap.add_argument("--uniform", type=int, default=20000)
    ap.add_argument("--band", type=int, default=20000)
    ap.add_argument("--band-width", type=float, default=0.03)
    ap.add_argument("--band-seeds", type=int, default=100000)
    ap.add_argument("--test-band", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    from sklearn.neighbors import KNeighborsClassifier

    case = resolve_case(a.case)
    system = PlantSystem(case)
    ell = lyapunov_ellipsoid(system, level=case.level)
    T = case.horizon
    sims = {"n": 0}

    def lab(z):
        sims["n"] += len(z)
        return label_details(system, z, T, ellipsoid=ell).labels

    lo, hi = system.lower, system.upper
    out = {"case": case.name, "dim": system.dim}
    t0 = time.perf_counter()
    test = band_test_set(lab, lo, hi, a.test_band, np.random.default_rng([a.seed, 0]))
    out["test_band"] = {"n": len(test.y), "stable_share": float(test.y.mean())}
    out["band_points_on_their_side"] = _band_side_share(lab, lo, hi, 100, np.random.default_rng([a.seed, 1]))
    sims["n"] = 0
    zu = uniform_points(lo, hi, a.uniform, np.random.default_rng([a.seed, 2]))
    ru = label_details(system, zu, T, ellipsoid=ell)
    yu = ru.labels
    rng = np.random.default_rng([a.seed, 3])
    band = band_test_set(lab, lo, hi, a.band, rng, width=a.band_width, n_seed=a.band_seeds)
    crossings = min(max(a.band // 4, 50), int(round(float(yu.mean()) * a.band_seeds)))  # about: stable seeds
    out["training"] = {"uniform": a.uniform, "uniform_stable_share": float(yu.mean()), "band": a.band,
                       "band_width": a.band_width, "band_crossings_about": crossings,
                       "band_simulations": sims["n"]}
    entry = ru.time_to_region[np.isfinite(ru.time_to_region)]
    out["entry_time_s"] = {"p5": float(np.percentile(entry, 5)), "p50": float(np.median(entry)),
                           "p95": float(np.percentile(entry, 95)), "max": float(entry.max()),
                           "share_after_0.75T": float((entry > 0.75 * T).mean())}
    fits = {}
    zb, yb = np.vstack([zu, band.z]), np.r_[yu, band.y]
    for name, z, y, look in (("uniform", zu, yu, None), ("uniform+band", zb, yb, None),
                             (f"uniform+band, lookahead {LOOKAHEAD} s", zb, yb, LOOKAHEAD)):
        m = StabilitySurrogate(system, hidden=TRAIN_HIDDEN, batch_size=TRAIN_BATCH_SIZE, out_of_domain="ignore",
                               lookahead=look)
        t = time.perf_counter()
        m.fit(z, y)
        row = {"fit_s": round(time.perf_counter() - t, 1),
               "test_band_accuracy": float((m.predict(test.z, threshold=0.5) == test.y).mean()),
               "stable_recall": float(m.predict(test.z[test.y], threshold=0.5).mean()),
               "own_band_training_accuracy": float((m.predict(band.z, threshold=0.5) == band.y).mean())}
        sc = hi - lo
        for k in (1, 5):
            knn = KNeighborsClassifier(k).fit((z - lo) / sc, y)
            row[f"knn{k}_test_band_accuracy"] = float((knn.predict((test.z - lo) / sc) == test.y).mean())
        fits[name] = row
    out["fits"] = fits
    n = system.dim // 2
    if n > 1:
        z0 = np.asarray(system.z0)
        single = []
        for k in range(n):
            zk = np.tile(z0, (len(test.z), 1))
            zk[:, 2 * k: 2 * k + 2] = test.z[:, 2 * k: 2 * k + 2]
            single.append(label_details(system, zk, T, ellipsoid=ell).labels)
        out["and_of_single_converter_labels"] = float((np.all(single, axis=0) == test.y).mean())
    out["seconds"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(out, indent=1))
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
