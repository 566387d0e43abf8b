"""What the states passed along labelled runs add to a surrogate near the boundary, at equal simulations.

    python benchmarks/along_labels.py [--case cases/three_strings.toml] [--uniform 10000] [--band 10000]
        [--along 6:0.15 3:0.06 6:0.3 10:0.5] [--seed 0] [--json out.json]

On the plant of ``--case`` (as ``roa train --case`` builds it): ``--uniform`` uniform points and
``--band`` points of a band of half-width 3 % around the boundary (``sampling.band_test_set``,
ideal near-boundary data) are labelled once; then, for each ``K:SPAN`` of ``--along``, the same
points are labelled again with ``solvers.label_details(..., along=K times evenly over (0, SPAN])``,
and the surrogate as ``roa train`` configures it (one cold fit) is trained on the points alone and
on the points plus the in-domain states passed.  Scored on a test band as the learner's validation
band (half-width 2 %): accuracy and the share of stable points recognised.  A sample of the states
passed is labelled afresh to show their labels are the solver's.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from sampling import band_test_set, uniform_points
from sampling.defaults import TRAIN_BATCH_SIZE, TRAIN_HIDDEN
from solvers import PlantSystem, label_details, lyapunov_ellipsoid, resolve_case
from surrogate import StabilitySurrogate

ROOT = Path(__file__).resolve().parents[1]


def _score(system, z, y, test) -> dict:
    m = StabilitySurrogate(system, hidden=TRAIN_HIDDEN, batch_size=TRAIN_BATCH_SIZE, out_of_domain="ignore")
    t = time.perf_counter()
    m.fit(z, y)
    return {"training_points": int(len(y)), "fit_s": round(time.perf_counter() - t, 1),
            "test_band_accuracy": float((m.predict(test.z, threshold=0.5) == test.y).mean()),
            "stable_recall": float(m.predict(test.z[test.y], threshold=0.5).mean())}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default=str(ROOT / "cases" / "three_strings.toml"))
    ap.add_argument("--uniform", type=int, default=10000)
    ap.add_argument("--band", type=int, default=10000)
    ap.add_argument("--along", nargs="+", default=["6:0.15", "3:0.06", "6:0.3", "10:0.5"])
    ap.add_argument("--test-band", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    case = resolve_case(a.case)
    system = PlantSystem(case)
    ell = lyapunov_ellipsoid(system, level=case.level)
    T = case.horizon
    lo, hi = system.lower, system.upper

    def lab(z):
        return label_details(system, z, T, ellipsoid=ell).labels

    t0 = time.perf_counter()
    test = band_test_set(lab, lo, hi, a.test_band, np.random.default_rng([a.seed, 0]))
    zu = uniform_points(lo, hi, a.uniform, np.random.default_rng([a.seed, 2]))
    band = band_test_set(lab, lo, hi, a.band, np.random.default_rng([a.seed, 3]), width=0.03, n_seed=100000)
    z0 = np.vstack([zu, band.z])
    t = time.perf_counter()
    y0 = lab(z0)
    out = {"case": case.name, "dim": system.dim, "points": int(len(y0)), "stable_share": float(y0.mean()),
           "label_s": round(time.perf_counter() - t, 1),
           "points_only": _score(system, z0, y0, test), "along": []}
    print(json.dumps({k: out[k] for k in ("case", "dim", "points", "label_s", "points_only")}), flush=True)
    rng = np.random.default_rng([a.seed, 4])
    for spec in a.along:
        k, span = spec.split(":")
        times = tuple(np.linspace(0, float(span), int(k) + 1)[1:])
        t = time.perf_counter()
        res = label_details(system, z0, T, ellipsoid=ell, along=times)
        label_s = time.perf_counter() - t
        al = res.along
        inside = system.in_domain(torch.as_tensor(al.z)).numpy()
        za, ya = al.z[inside], al.labels[inside]
        pick = rng.choice(len(ya), size=min(2000, len(ya)), replace=False)
        row = {"times": int(k), "span_s": float(span), "label_s": round(label_s, 1), "states_passed": int(len(ya)),
               "their_stable_share": float(ya.mean()),
               "fresh_labels_agree": float((lab(za[pick]) == ya[pick]).mean()),
               "points_unchanged": bool(np.array_equal(res.labels, y0)),
               **_score(system, np.vstack([z0, za]), np.r_[y0, ya], test)}
        out["along"].append(row)
        print(json.dumps(row), flush=True)
    out["seconds"] = round(time.perf_counter() - t0, 1)
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
