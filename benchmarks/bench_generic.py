"""Generic ODEs as their users pose them: a driven pendulum (strict and wrapped labels, learned), a friction
oscillator; and attractor labels on pybasin's four cases, side by side with it.

    python benchmarks/bench_generic.py [--points 4000] [--budget 5000] [--test 5000] [--uniform 20000]
        [--horizon 1000] [--friction-points 4000] [--skip-learn] [--skip-settle] [--json out.json]
        [--peer-truths PYBASIN/tests/integration [--peer-python PY --peer-src PYBASIN] [--repeats 3]
         [--peer-study] [--cases pendulum,friction,duffing,lorenz] [--method dopri5|dop853]]

With ``--peer-truths`` (the integration tests of pybasin's repository: its ground truths and
reference shares), each of its four cases (``cases/basins/{pendulum,friction,duffing,lorenz}.py``,
its parameters, horizons, tails, templates and points) is labelled by
``solvers.attractor_labels`` at its tolerances (1e-8 / 1e-6), one core, and scored: labels equal
to its ground truths, the Matthews correlation, each basin share against its reference share in
its standard errors, points/s.  With ``--peer-python`` (an interpreter with pybasin 0.2.0 and JAX;
it needs Python >= 3.12) and ``--peer-src`` (its repository, for ``case_studies/``), pybasin runs
the same case on the same points in a subprocess (``benchmarks/peer_pybasin.py``), interleaved
with the project's runs, ``--repeats`` times each: its ``run()`` seconds, cold (JAX compiles) and
warm (a second run in the same process).  ``--method`` labels every case with that integrator pair
instead of each problem file's own (``options``).

The basin-stability literature's damped driven pendulum (damping 0.1, torque 0.5, K = 1; box
theta in theta* +- pi, omega in [-10, 10] rad/s; horizon 1000 s), declared with a periodic angle
(``ODESystem(..., periodic={0: 2 pi})``), on one core, side by side in one run:

* labels/s of ``solvers.label`` strict (settles at theta* itself) and wrapped
  (``modulo_period=True``: at theta* + 2 pi m), at the default tolerances (1e-5) and at the
  peer's rtol 1e-8 / atol 1e-6, each with the orbit watch off and on (``orbit_exit``: a run that
  has converged onto the rotating orbit stops), with the settled share and the labels the watch
  changed (and how many of those the tolerance decides: without the watch, 1e-5 and 1e-8 give
  them different labels);
* what limits the surrogate on this striped basin: one fit on ``--uniform`` uniform wrapped
  labels, its accuracy on its own training points and on the test points (equal: the network
  cannot fit the stripes), without and with Fourier features of its inputs (``fourier=5``);
* ``sampling.ActiveLearner`` on wrapped labels with ``--budget`` labels, the model's periodic
  angle as sine and cosine (what the learner gives it) with 5 octaves of Fourier features (also
  with the states along each run as training data, :data:`ALONG`), without them, and as a
  linear angle (``periodic={}``), scored on ``--test`` fresh uniform points.

The stick-slip friction oscillator of the same literature (belt speed 1.5, damping ratio 0.05,
static / dynamic friction 2, dynamic 0.5, v0 = 0.5; disp in [0.5, 2.5], vel in [-2, 0]; 500 s;
steady sliding or a stick-slip limit cycle): the same rows, ``--friction-points`` points.

The peer package (pybasin 0.2.0, JAX, float32) needs Python >= 3.12 and its case-study scripts,
which this machine does not have, so it is not run here; its figures were measured on this
machine, one core, at its tolerances (1e-8 / 1e-6): on the friction oscillator 587 points/s on
4,000 points (:data:`PEER_FRICTION_RATE`, basin share 0.3165, bSTAB 0.312); on the pendulum 1.5x
faster than this project's wrapped labels were then, when every rotating run went to the
horizon (basin share 0.152, bSTAB 0.152): the rows with the watch off.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

import solvers
from sampling import ActiveLearner
from sampling.defaults import TRAIN_BATCH_SIZE, TRAIN_HIDDEN
from surrogate import StabilitySurrogate


def pendulum(alpha: float = 0.1, torque: float = 0.5, k: float = 1.0) -> solvers.ODESystem:
    """theta'' = -alpha theta' + torque - k sin(theta), its angle periodic."""
    th0 = math.asin(torque / k)

    def f(t, z):
        return torch.stack([z[:, 1], -alpha * z[:, 1] + torque - k * torch.sin(z[:, 0])], 1)

    return solvers.ODESystem(f, 2, [th0, 0.0], [th0 - math.pi, -10.0], [th0 + math.pi, 10.0],
                             periodic={0: 2 * math.pi}, name="damped driven pendulum")


def friction_oscillator(vd: float = 1.5, xi: float = 0.05, musd: float = 2.0, mud: float = 0.5,
                        v0: float = 0.5) -> solvers.ODESystem:
    """disp' = vel, vel' = -disp - 2 xi vel - friction, in the slip, transition and stick regimes."""

    def f(t, z):
        disp, vel = z[:, 0], z[:, 1]
        vrel = vel - vd
        ff = mud + mud * (musd - 1.0) * torch.exp(-vrel.abs() / v0)
        slip, trans = vrel.abs() > 1e-4, (disp + 2 * xi * vel).abs() > mud * musd
        acc = torch.where(slip, -disp - 2 * xi * vel - torch.tanh(50 * vrel) * ff,
                          torch.where(trans, -disp - 2 * xi * vel + mud * musd * torch.tanh(50 * ff), -(vel - vd)))
        return torch.stack([torch.where(slip | trans, vel, torch.full_like(vel, vd)), acc], 1)

    x0 = mud + mud * (musd - 1.0) * math.exp(-vd / v0)
    return solvers.ODESystem(f, 2, [x0, 0.0], [0.0, -2.5], [3.0, 0.5], name="friction oscillator")


#: The peer's rate measured on this machine (issue record; pybasin 0.2.0, JAX, float32, one core) on
#: the friction oscillator, 4,000 points at rtol 1e-8 / atol 1e-6 [points/s].
PEER_FRICTION_RATE = 587.0
#: Octaves of Fourier features of the pendulum's model (``StabilitySurrogate(fourier=...)``).
FOURIER = 5


def _rates(system, z, horizon, rows, *, wrapped=None, tolerances=None) -> dict:
    """Labels/s of ``solvers.label`` with the orbit watch off and on, at each tolerance pair."""
    out, labels = [], {}
    for rtol, atol in tolerances:
        for watch in (False, True):
            opts = {} if wrapped is None else {"modulo_period": wrapped}
            t = time.perf_counter()
            y = solvers.label(system, z, horizon=horizon, kind="roa", rtol=rtol, atol=atol, orbit_exit=watch, **opts)
            s = time.perf_counter() - t
            labels[(rtol, watch)] = y
            out.append({"case": system.name, "labels": rows, "rtol": rtol, "atol": atol, "orbit_exit": watch,
                        "points_per_s": round(len(z) / s, 1), "seconds": round(s, 2), "settled_share": float(y.mean())})
        out[-1]["labels_changed"] = int((labels[(rtol, True)] != labels[(rtol, False)]).sum())
    # of those, the ones whose label the tolerance decides (without the watch, 1e-5 and 1e-8 disagree)
    loose, tight = (labels[(r, False)] for r, _ in tolerances)
    for r in out:
        if "labels_changed" in r:
            changed = labels[(r["rtol"], True)] != labels[(r["rtol"], False)]
            r["changed_and_tolerance_decided"] = int((changed & (loose != tight)).sum())
    return {"rows": out, "labels": labels}


#: The surrogates compared, as (name, StabilitySurrogate options): the learner's model of wrapped
#: labels (periodic angle as sine and cosine) with and without Fourier features, and a linear angle.
INPUTS = ((f"sine and cosine, {FOURIER} octaves", {"fourier": FOURIER}), ("sine and cosine", {}),
          ("linear", {"periodic": {}}))
#: States along each run that join the training data at no simulation (``ActiveLearner(along=...)``) [s].
ALONG = (1.0, 2.0, 3.0, 4.0, 6.0, 8.0)


def _template(pend, **options) -> StabilitySurrogate:
    return StabilitySurrogate(pend, hidden=TRAIN_HIDDEN, batch_size=TRAIN_BATCH_SIZE, out_of_domain="ignore",
                              **options)


def _uniform_fits(pend, a, zt, yt) -> list:
    """What limits the model: one fit on ``--uniform`` uniform wrapped labels, its accuracy on them
    (train) and on the test points; a network that cannot fit the stripes scores the same on both."""
    z = np.random.default_rng(7).uniform(pend.lower, pend.upper, (a.uniform, 2))
    y = solvers.label(pend, z, horizon=a.horizon, kind="roa", modulo_period=True, orbit_exit=True)
    rows = []
    for name, options in INPUTS[:2]:
        t = time.perf_counter()
        m = _template(pend, periodic={0: 2 * math.pi}, **options).fit(z, y)
        rows.append({"inputs": name, "labels": a.uniform, "train_accuracy": float((m.predict(z) == y).mean()),
                     "test_accuracy": float((m.predict(zt) == yt).mean()), "fit_s": round(time.perf_counter() - t, 1)})
        print(f"one fit on {a.uniform} uniform labels, angle as {name}: train {rows[-1]['train_accuracy']:.2%}, "
              f"test {rows[-1]['test_accuracy']:.2%} ({rows[-1]['fit_s']} s)")
    return rows


def _learned(pend, a, zt, yt) -> list:
    """``ActiveLearner`` on wrapped labels with ``--budget`` labels, per model input, on the test points."""
    rows = []
    for name, options, along in ((*INPUTS[0], ALONG), *((*i, None) for i in INPUTS)):
        learner = ActiveLearner(pend, _template(pend, **options), horizon=10.0, kind="roa", roa_horizon=a.horizon,
                                n_val=1000, n_val_band=500, final_epochs=100, round_epochs=25,
                                label_options={"modulo_period": True, "orbit_exit": True}, along=along)
        name = name + (", along" if along else "")
        t = time.perf_counter()
        model, hist = learner.run(label_budget=a.budget, batch_size=500)
        acc = float((model.predict(zt, threshold=0.5) == yt).mean())
        rows.append({"angle_input": name, "labels_used": hist.rounds[-1]["labels_used"],
                     "training_points": len(learner.data_["z"]), "test_accuracy": acc,
                     "seconds": round(time.perf_counter() - t, 1)})
        print(f"learned, angle as {name}: {acc:.2%} on {a.test} test points with "
              f"{hist.rounds[-1]['labels_used']} labels, {rows[-1]['training_points']} training points "
              f"({rows[-1]['seconds']} s)")
    return rows


#: pybasin's four cases: the project's problem file, its ground truth and its reference shares (under its
#: tests/integration).
PEER_CASES = {
    "pendulum": ("pendulum/ground_truths/case1/main_pendulum_case1.csv", "pendulum/main_pendulum_case1.json"),
    "friction": ("friction/ground_truths/main/main_friction.csv", "friction/main_friction_case1.json"),
    "duffing": ("duffing/ground_truths/main/main_duffing.csv", "duffing/main_duffing_supervised.json"),
    "lorenz": ("lorenz/ground_truths/main/main_lorenz.csv", "lorenz/main_lorenz.json"),
}
CASES = Path(__file__).resolve().parents[1] / "cases" / "basins"


def peer_shares(table, ref: dict) -> list:
    """Each attractor's share in ``table`` (a ``BasinStability``) beside pybasin's reference share ``ref``
    (its JSON: ``data`` and the ``label_map`` of its names), in its standard errors."""
    rename = ref.get("label_map", {})
    shares = []
    for d in ref["data"]:
        if d["label"] == "NaN" and d["absNumMembers"] == 0:
            continue
        name = rename.get(d["label"], d["label"])
        mine = next((table.share(k) for k in table.columns["attractor"] if rename.get(k, k) == name), 0.0)
        shares.append({"attractor": name, "share": mine, "reference": d["basinStability"],
                       "reference_se": d["standardError"],
                       "in_se": abs(mine - d["basinStability"]) / max(d["standardError"], 1e-12)})
    return shares


def _peer_run(a, case: str, n: int) -> dict:
    """pybasin on ``case`` in a subprocess of the peer's interpreter, one thread: its JSON."""
    env = {**os.environ, "PYTHONPATH": str(a.peer_src), "OMP_NUM_THREADS": "1",
           "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "peer.json"
        subprocess.run([a.peer_python, str(Path(__file__).with_name("peer_pybasin.py")), case, str(n), str(out)],
                       check=True, env=env, cwd=a.peer_src, capture_output=True)
        return json.loads(out.read_text())


def _attractor_cases(a) -> list:
    """Attractor labels on pybasin's four cases against its ground truths, shares and (optionally) its speed."""
    from sklearn.metrics import matthews_corrcoef

    rows = []
    over = {"method": a.method} if a.method else {}
    for case, (truth_csv, ref_json) in PEER_CASES.items():
        if a.cases and case not in a.cases.split(","):
            continue
        with open(Path(a.peer_truths) / truth_csv, newline="") as fh:
            table = list(csv.DictReader(fh))
        cols = [k for k in table[0] if k.startswith("x")]
        z = np.array([[float(r[c]) for c in cols] for r in table])
        truth = np.array([r["label"] for r in table])
        ref = json.loads((Path(a.peer_truths) / ref_json).read_text())
        rename = ref.get("label_map", {})
        problem = solvers.load_problem(CASES / f"{case}.py")
        ours, peer = [], []
        for _ in range(a.repeats):
            t = time.perf_counter()
            lab = problem.labels(z, **over)
            ours.append(time.perf_counter() - t)
            if a.peer_python:
                peer.append(_peer_run(a, case, len(z)))
        names = np.array([rename.get(x, x) for x in lab.names])
        shares = peer_shares(solvers.basin_stability(lab), ref)
        row = {"case": case, "points": len(z), "agreement": float((names == truth).mean()),
               "mcc": float(matthews_corrcoef(truth, names)), "points_per_s": len(z) / float(np.median(ours)),
               "seconds": [round(x, 2) for x in ours], "shares": shares,
               "attractors": [{"name": x.name, "kind": x.kind, "period": x.period} for x in lab.attractors]}
        if peer:
            row["peer_points_per_s"] = len(z) / float(np.median([p["seconds"] for p in peer]))
            row["peer_warm_points_per_s"] = len(z) / float(np.median([p["seconds_warm"] for p in peer]))
            row["peer_agreement"] = float((np.array(peer[0]["labels"]) == truth).mean())
        rows.append(row)
        worst = max(sh["in_se"] for sh in shares)
        line = (f"{case:9} {len(z):6d} points: labels equal to the peer's ground truth {row['agreement']:.4%}, "
                f"MCC {row['mcc']:.4f}, shares within {worst:.2f} SE, {row['points_per_s']:.0f} points/s")
        if peer:
            line += (f"; pybasin {row['peer_points_per_s']:.0f} cold / {row['peer_warm_points_per_s']:.0f} warm "
                     f"points/s: {row['points_per_s'] / row['peer_points_per_s']:.2f}x / "
                     f"{row['points_per_s'] / row['peer_warm_points_per_s']:.2f}x")
        print(line)
        for x in lab.attractors:
            print(f"    {x.name:20} {x.describe()}")
    return rows


def _lorenz_study(a) -> list:
    """pybasin's Lorenz sigma study (25 values of sigma, 2,000 points each): the project's study on its points,
    each value against its ground truth and reference shares."""
    from sklearn.metrics import matthews_corrcoef

    root = Path(a.peer_truths) / "lorenz"
    index = list(csv.DictReader(open(root / "ground_truths" / "sigmaStudy" / "parameter_index.csv", newline="")))
    ref = json.loads((root / "main_lorenz_sigma_study.json").read_text())
    rename = {f"bs_{k}": v for k, v in ref["label_map"].items()} | {"bs_unbounded": "unbounded"}
    problem = solvers.load_problem(CASES / "lorenz.py")
    tables = []
    for row in index:
        with open(root / "ground_truths" / "sigmaStudy" / row["filename"], newline="") as fh:
            tables.append(list(csv.DictReader(fh)))
    z = np.array([[float(r[c]) for c in ("x1", "x2", "x3")] for r in tables[0]])
    values = [float(r["parameter_value"]) for r in index]
    t = time.perf_counter()
    study = problem.study(z, values=values, **({"method": a.method} if a.method else {}))
    seconds = time.perf_counter() - t
    rows = []
    for k, (sigma, table, lab) in enumerate(zip(values, tables, study.labels)):
        zk = np.array([[float(r[c]) for c in ("x1", "x2", "x3")] for r in table])
        truth = np.array([r["label"] for r in table])
        same = bool(np.abs(zk - z).max() < 1e-6)
        d = next(x for x in ref["data"] if abs(x["parameter"] - sigma) < 1e-9)
        off = {name: abs(study.columns[f"share {name}"][k] - d[key]) / max(d["err" + key[2:]], 1e-12)
               for key, name in rename.items() if f"share {name}" in study.columns}
        rows.append({"sigma": sigma, "same_points": same, "agreement": float((lab.names == truth).mean()),
                     "mcc": float(matthews_corrcoef(truth, lab.names)), "worst_share_in_se": max(off.values()),
                     "shares": {n: float(study.columns[f"share {n}"][k]) for n in rename.values()
                                if f"share {n}" in study.columns}})
        print(f"sigma {sigma:.4f}: labels equal {rows[-1]['agreement']:.2%}, MCC {rows[-1]['mcc']:.4f}, shares within "
              f"{rows[-1]['worst_share_in_se']:.2f} SE" + ("" if same else " (points differ from the first value's)"))
    print(f"Lorenz sigma study: {len(values)} values x {len(z)} points in {seconds:.0f} s "
          f"({len(values) * len(z) / seconds:.0f} points/s)")
    return rows


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=4000)
    ap.add_argument("--budget", type=int, default=5000)
    ap.add_argument("--test", type=int, default=5000)
    ap.add_argument("--uniform", type=int, default=20000)
    ap.add_argument("--horizon", type=float, default=1000.0)
    ap.add_argument("--friction-points", type=int, default=4000)
    ap.add_argument("--skip-learn", action="store_true")
    ap.add_argument("--skip-settle", action="store_true", help="only the attractor cases")
    ap.add_argument("--peer-truths", default=None, help="pybasin's tests/integration folder")
    ap.add_argument("--peer-python", default=None)
    ap.add_argument("--peer-src", default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--peer-study", action="store_true", help="also pybasin's Lorenz sigma study (with --peer-truths)")
    ap.add_argument("--cases", default=None, help="with --peer-truths: some of " + ",".join(PEER_CASES))
    ap.add_argument("--method", default=None,
                    help="with --peer-truths: the integrator's pair for every case (default: each problem file's)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    out = {}
    if a.peer_truths:
        out["attractors"] = _attractor_cases(a)
        if a.peer_study:
            out["lorenz_sigma_study"] = _lorenz_study(a)
    if a.skip_settle:
        if a.json:
            Path(a.json).write_text(json.dumps(out, indent=1))
        return out
    tolerances = ((solvers.region.labels.LABEL_RTOL, solvers.region.labels.LABEL_ATOL), (1e-8, 1e-6))
    pend = pendulum()
    z = np.random.default_rng(0).uniform(pend.lower, pend.upper, (a.points, 2))
    rows = []
    for wrapped in (False, True):
        rows += _rates(pend, z, a.horizon, "wrapped" if wrapped else "strict", wrapped=wrapped,
                       tolerances=tolerances)["rows"]
    fr = friction_oscillator()
    zf = np.random.default_rng(42).uniform([0.5, -2.0], [2.5, 0.0], (a.friction_points, 2))
    rows += _rates(fr, zf, 500.0, "strict", tolerances=tolerances)["rows"]
    out.update({"horizon_s": a.horizon, "points": a.points, "friction_points": a.friction_points,
                "labelling": rows, "peer_friction_points_per_s": PEER_FRICTION_RATE})
    print(f"{'case':24} {'labels':8} {'rtol':>7} {'atol':>7} {'watch':>5} {'points/s':>9} {'settled':>8}  "
          "changed by the watch (of them, tolerance-decided)")
    for r in rows:
        same = f"{r['labels_changed']} ({r['changed_and_tolerance_decided']})" if "labels_changed" in r else ""
        watch = "on" if r["orbit_exit"] else "off"
        print(f"{r['case']:24} {r['labels']:8} {r['rtol']:7.0e} {r['atol']:7.0e} {watch:>5} "
              f"{r['points_per_s']:9.1f} {r['settled_share']:8.4f}  {same}")
    peer = [r for r in rows if r["case"] == fr.name and r["rtol"] == 1e-8 and r["orbit_exit"]][0]
    print(f"friction oscillator at 1e-8 / 1e-6 with the watch: {peer['points_per_s'] / PEER_FRICTION_RATE:.2f}x the "
          f"peer's {PEER_FRICTION_RATE:.0f} points/s (recorded, not side by side)")
    if not a.skip_learn:
        zt = np.random.default_rng(1).uniform(pend.lower, pend.upper, (a.test, 2))
        yt = solvers.label(pend, zt, horizon=a.horizon, kind="roa", modulo_period=True, orbit_exit=True)
        out["uniform_fits"] = _uniform_fits(pend, a, zt, yt)
        out["learned"] = _learned(pend, a, zt, yt)
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
