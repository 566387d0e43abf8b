"""The basin surrogate on pybasin's four cases, scored on pybasin's own ground truths.

    python benchmarks/bench_basin_surrogate.py --peer-truths PYBASIN/tests/integration [--budget 2000]
        [--cases pendulum,friction,duffing,lorenz] [--queries 100000] [--verified-queries 20000] [--seed 0]
        [--json OUT.json]

For each case (the shipped problem files, ``cases/basins/*.py``): ``learn_basins`` trains a basin
surrogate by active learning on ``--budget`` labels, then answers on the ground-truth points of
pybasin's repository (labelled by pybasin's own integration and classifier: independent of the
project's labels), side by side in one run:

- accuracy of the surrogate alone, and of its verified answers (the solver answers where the top
  class probability is below the calibrated confidence), with the share sent to the solver;
- each basin share of the verified answers against pybasin's reference share, in its standard errors;
- queries/s of the surrogate (``predict_proba`` on ``--queries`` uniform points of the sample box,
  one torch thread) against the solver's labels/s on the ground-truth points, and the verified
  answers/s on ``--verified-queries`` uniform points (the solver's calls on the unsure ones included)
  against the same.

One thread, quiet machine: ``OMP_NUM_THREADS=1``.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import solvers  # noqa: E402
from bench_generic import CASES, PEER_CASES, peer_shares  # noqa: E402  (pybasin's cases, their files, shares)
from sampling.basin_learning import learn_basins  # noqa: E402

def _truth(root: Path, case: str):
    truth_csv, ref_json = PEER_CASES[case]
    with open(root / truth_csv, newline="") as fh:
        table = list(csv.DictReader(fh))
    cols = [k for k in table[0] if k.startswith("x")]
    z = np.array([[float(r[c]) for c in cols] for r in table])
    ref = json.loads((root / ref_json).read_text())
    return z, np.array([r["label"] for r in table]), ref


def run_case(case: str, a) -> dict:
    problem = solvers.load_problem(CASES / f"{case}.py")
    z, truth, ref = _truth(Path(a.peer_truths), case)
    rename = ref.get("label_map", {})
    learning = learn_basins(problem, budget=a.budget, seed=a.seed)
    model, labeller = learning.model, learning.labeller

    def peer_names(names):
        return np.array([rename.get(str(x), str(x)) for x in names])

    runs = labeller.runs
    ans = model.answer(z, verify=labeller, out_of_domain="ignore")
    plain = peer_names(np.asarray(model.classes_)[ans.proba.argmax(1)])  # the model alone
    sent_runs = labeller.runs - runs
    t = time.perf_counter()
    problem.labels(z)
    solver_s = time.perf_counter() - t
    zq = problem.sample(a.queries, a.seed + 1)
    model.predict_proba(zq[:1000], out_of_domain="ignore")  # warm
    t = time.perf_counter()
    model.predict_proba(zq, out_of_domain="ignore")
    query_s = time.perf_counter() - t
    zv = zq[: a.verified_queries]
    t = time.perf_counter()
    sent_uniform = model.answer(zv, verify=labeller, out_of_domain="ignore").verified.mean()
    verified_s = time.perf_counter() - t
    verified = peer_names(ans.label)
    shares = peer_shares(solvers.basin_stability(ans.label, labeller.attractors), ref)
    row = {"case": case, "points": len(z), "labels_used": int(len(learning.z)), "classes": list(model.classes_),
           "learn_seconds": round(learning.seconds, 1), "accuracy": float((plain == truth).mean()),
           "verified_accuracy": float((verified == truth).mean()), "sent": float(ans.verified.mean()),
           "solver_runs_sent": int(sent_runs), "confidence": model.verify_confidence_,
           "queries_per_s": a.queries / query_s, "solver_labels_per_s": len(z) / solver_s,
           "verified_answers_per_s": len(zv) / verified_s, "sent_uniform": float(sent_uniform), "shares": shares,
           "test": learning.test}
    row["query_over_solver"] = row["queries_per_s"] / row["solver_labels_per_s"]
    row["verified_over_solver"] = row["verified_answers_per_s"] / row["solver_labels_per_s"]
    worst = max(s["in_se"] for s in shares)
    print(f"{case:9} {len(z)} pybasin points, {row['labels_used']} labels ({row['learn_seconds']:.0f} s): "
          f"surrogate {row['accuracy']:.2%}, verified {row['verified_accuracy']:.2%} with {row['sent']:.1%} sent; "
          f"shares within {worst:.2f} SE; {row['queries_per_s']:,.0f} queries/s vs {row['solver_labels_per_s']:,.0f} "
          f"labels/s ({row['query_over_solver']:,.0f}x); verified {row['verified_answers_per_s']:,.0f}/s "
          f"({row['verified_over_solver']:.1f}x, {sent_uniform:.1%} of {len(zv)} uniform points sent)", flush=True)
    return row


def main(argv=None) -> list:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--peer-truths", required=True, help="pybasin's tests/integration folder")
    ap.add_argument("--budget", type=int, default=2000)
    ap.add_argument("--cases", default=",".join(PEER_CASES))
    ap.add_argument("--queries", type=int, default=100_000)
    ap.add_argument("--verified-queries", type=int, default=20_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    rows = [run_case(c, a) for c in a.cases.split(",")]
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2, default=float))
    return rows


if __name__ == "__main__":
    main()
