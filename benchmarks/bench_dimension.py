"""The loop at higher dimension: one plant as 1, 2, 3, 5 machine equivalents (dimension 4, 6, 8, 12).

    python benchmarks/bench_dimension.py [--case cases/five_strings.toml] [--dims 4,6,8,12]
        [--budget 3000] [--batch-size 300] [--label-points 1000] [--reverse-rtol 1e-10]
        [--uniform-max 24000] [--islands] [--json out.json]
    python benchmarks/bench_dimension.py --roa-train [--dims 4,6,8,12] [--compare REV] [--train-args ARGS]
        [--json out.json]

``--roa-train`` runs the README's command, ``roa train --case CASE --out DIR`` with its defaults,
once per dimension: the seed case (d = 4), ``cases/three_strings.toml`` as two equivalents (d = 6)
and as it is (d = 8), ``cases/five_strings.toml`` (d = 12), and reads each run's ``metrics.json``
(its own test sets): band and uniform accuracy, stable points recognised as stable (band and
uniform), verified queries sent to the solver (band and uniform), threshold, the false-stable
bound, wall time, simulations, training points and the saved model's query rate (``stable_proba`` of
100,000 uniform points on one thread, the model loaded with its system).  ``--compare REV`` runs the same commands
from a git worktree of commit ``REV``, one after the other on the same machine, and prints both
side by side; ``--train-args`` adds ``roa train`` options to this tree's runs only.

The plant of ``--case`` (a network description with strings) is reduced to ``k`` equivalents
(``d = 2 (k + 1)`` with the STATCOM); for each dimension, side by side:

* labels/s: forward TLRoA labels of uniform points (``solvers.label``);
* active learning as ``roa train`` runs it (``sampling.ActiveLearner`` with the CLI's network
  and final fit, no baseline inside the run), and a uniform sample of the same sizes
  (as ``sampling.uniform_baseline``, at ``budget x 1/16 .. 1`` and on, doubling, up to
  ``--uniform-max`` labels), both judged on the learner's validation sets (fresh solver labels:
  uniform points and a band around the boundary);
* the labels each needs to reach 99 % uniform and 95 % band accuracy and their ratio (active
  / uniform; "> budget" where uniform does not get there);
* the labels active learning needs to reach the band accuracy uniform sampling reaches with
  the whole budget, as a fraction of the budget (the goal at dimension 8: <= 1/10), and the
  other way round, the labels the uniform sample needs to reach what active learning reaches
  with the budget (uniform and band accuracy; "> uniform-max" where it does not), and the labels
  active learning needs to reach what the largest uniform sample (``--uniform-max``) reaches, as
  a fraction of that sample;
* the wall time of the run (the ``roa train`` equivalent), split into labelling and training;
  ``--reverse-rtol`` sets the tolerance of the reverse-time runs (default theirs, 1e-10).

``--islands`` also trains at dimension 8 and looks for islands on 2-D and 3-D slices through the
equilibrium (a 7-D hyperplane grid is impossible), each component checked by the solver.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from sampling import ActiveLearner, error_rates, evaluate
from sampling.defaults import FINAL_EPOCHS, TRAIN_HIDDEN
from sampling.systems import labeller_for_model
from solvers import PlantSystem, label, lyapunov_ellipsoid
from solvers.network.description import parse_description
from solvers.case_files import load_network_case
from solvers.network.reduction import read_case_dict
from surrogate import StabilitySurrogate, find_islands_through

ROOT = Path(__file__).resolve().parents[1]


def _first(rows, key, target):
    for r in rows:
        if r[key]["accuracy"] >= target:
            return int(r["labels_used"])
    return None


def _fmt(v):
    return "-" if v is None else (f"{v:.3f}" if isinstance(v, float) else str(v))


def slices_through_equilibrium(model, system, resolution_2d: int = 101, resolution_3d: int = 21) -> list[dict]:
    """Islands on 2-D and 3-D slices through the equilibrium (other states at their equilibrium values)."""
    label_fn = labeller_for_model(model, system)
    d = system.dim
    out = []
    slices = [((0, 1), resolution_2d), ((0, 2), resolution_2d), ((0, d - 2), resolution_2d), ((2, 4), resolution_2d),
              ((0, 2, 4), resolution_3d), ((0, 2, d - 2), resolution_3d), ((0, 1, 2), resolution_3d)]
    for axes, res in slices:
        rep = find_islands_through(model, system.z0, axes, resolution=res, label_fn=label_fn, equilibrium=system.z0)
        out.append({"slice": "-".join(system.names[a] for a in axes), "stable": rep.n_stable_components,
                    "islands": rep.n_islands, "holes": rep.n_holes, "confirmed": rep.all_confirmed})
    return out


def _uniform_curve(learner, counts, seed: int) -> list[dict]:
    """As ``sampling.uniform_baseline`` (a fresh model per count, judged on the learner's validation
    sets), except that a sample holding one class only (no stable point:
    common at dimension 12) is scored as the constant classifier it forces instead of failing."""
    val = learner.validation_
    system = learner.system
    bz, by = np.zeros((0, system.dim)), np.zeros(0, bool)
    out = []
    for r, n in enumerate(counts):
        rng = np.random.default_rng([seed, r, 7])
        nz = rng.uniform(system.lower, system.upper, size=(n - len(bz), system.dim))
        bz, by = np.vstack([bz, nz]), np.concatenate([by, learner.label_fn(nz)])
        if by.all() or not by.any():
            ev = {k: error_rates(np.full(len(ts.y), bool(by[0])), ts.y) for k, ts in val.items()}
            ev["one_class"] = True
        else:
            m = learner.new_model().fit(bz, by)
            ev = evaluate(m, val)
        out.append({"round": r, "labels_used": int(len(bz)), "val_uniform": ev["uniform"], "val_band": ev["band"],
                    "stable_labels": int(by.sum())})
    return out


def run_dimension(case_path, k: int, n_strings: int, args) -> dict:
    eq = "one" if k == 1 else ("each" if k == n_strings else k)
    case = load_network_case(case_path, equivalents=eq)
    system = PlantSystem(case)
    ell = lyapunov_ellipsoid(system, level=case.level)
    rng = np.random.default_rng([args.seed, 1])
    z = rng.uniform(system.lower, system.upper, size=(args.label_points, system.dim))
    t = time.perf_counter()
    y = label(system, z, horizon=case.horizon, kind="tlroa", ellipsoid=ell)
    lps = len(z) / (time.perf_counter() - t)

    template = StabilitySurrogate(system, hidden=TRAIN_HIDDEN, seed=args.seed, out_of_domain="ignore")
    learner = ActiveLearner(system, template, horizon=case.horizon, seed=args.seed, ellipsoid=ell,
                            n_val=args.n_val, n_val_band=args.n_val_band, final_epochs=FINAL_EPOCHS,
                            reverse_options=None if args.reverse_rtol is None else
                            {"rtol": args.reverse_rtol, "atol": args.reverse_rtol})
    t = time.perf_counter()
    model, history = learner.run(label_budget=args.budget, batch_size=args.batch_size)
    t_run = time.perf_counter() - t
    rounds = history.rounds
    counts = sorted({max(100, int(args.budget * f)) for f in (1 / 16, 1 / 8, 1 / 4, 1 / 2, 1)})
    while counts[-1] * 2 <= args.uniform_max:
        counts.append(counts[-1] * 2)
    t = time.perf_counter()
    base = _uniform_curve(learner, counts, args.seed)
    t_base = time.perf_counter() - t
    at_budget = [r for r in base if r["labels_used"] <= args.budget][-1]
    out = {
        "dimension": system.dim, "equivalents": k, "ports": [c.name for c in case.converters],
        "labels_per_s": lps, "stable_fraction": float(y.mean()),
        "al_rounds": len(rounds), "stopped": history.stopped, "labels_used": rounds[-1]["labels_used"],
        "al_final": {"uniform": rounds[-1]["val_uniform"]["accuracy"], "band": rounds[-1]["val_band"]["accuracy"]},
        "uniform_final": {"uniform": at_budget["val_uniform"]["accuracy"], "band": at_budget["val_band"]["accuracy"],
                          "labels": at_budget["labels_used"]},
        "seconds": {"run": t_run, "labelling": sum(r["label_seconds"] for r in rounds),
                    "training": sum(r["train_seconds"] for r in rounds), "uniform_curve": t_base},
        "history": history.to_dict(), "uniform_curve": base,
    }
    for key, target, name in (("val_uniform", 0.99, "uniform99"), ("val_band", 0.95, "band95")):
        a, u = _first(rounds, key, target), _first(base, key, target)
        out[name] = {"active": a, "uniform": u, "ratio": (a / u) if (a is not None and u is not None) else None}
    target = at_budget["val_band"]["accuracy"]
    reach = _first(rounds, "val_band", target)
    out["reach_uniform_final_band"] = {"target": target, "labels": reach,
                                       "fraction_of_budget": None if reach is None else reach / at_budget["labels_used"]}
    for key, name in (("val_uniform", "uniform"), ("val_band", "band")):
        goal = base[-1][key]["accuracy"]  # what the largest uniform sample reaches
        need = _first(rounds, key, goal)
        out[f"al_to_uniform_max_{name}"] = {"target": goal, "labels": need, "uniform_labels": base[-1]["labels_used"],
                                            "fraction": None if need is None else need / base[-1]["labels_used"]}
        goal = rounds[-1][key]["accuracy"]
        need = _first(base, key, goal)
        out[f"uniform_to_al_{name}"] = {"target": goal, "labels": need,
                                        "ratio_al_to_uniform": None if need is None else rounds[-1]["labels_used"] / need}
    if args.islands and system.dim == 8:
        t = time.perf_counter()
        out["slices"] = slices_through_equilibrium(model, system)
        out["seconds"]["slices"] = time.perf_counter() - t
    return out


#: The case of each dimension for ``--roa-train``: (case argument, equivalents to set or None).
TRAIN_CASES = {4: ("seed", None), 6: ("cases/three_strings.toml", 2), 8: ("cases/three_strings.toml", None),
               12: ("cases/five_strings.toml", None)}


def _train_case(tree: Path, dim: int, work: Path) -> str:
    case, eq = TRAIN_CASES[dim]
    if eq is None:
        return case
    text = (tree / case).read_text()
    if 'equivalents = "each"' not in text:
        raise SystemExit(f"{case} has no 'equivalents = \"each\"' line to set {eq} equivalents in")
    p = work / f"d{dim}.toml"
    p.write_text(text.replace('equivalents = "each"', f"equivalents = {eq}"))
    return str(p)


def roa_train_run(tree: Path, dim: int, work: Path, extra: tuple[str, ...] = ()) -> dict:
    """``roa train`` of dimension ``dim`` with the code of ``tree`` (and the options ``extra``); the
    figures of its metrics.json."""
    import os
    import subprocess
    import sys

    out = work / f"run-d{dim}"
    cmd = [sys.executable, "-m", "sampling.cli", "train", "--case", _train_case(tree, dim, work), "--out", str(out),
           "--quiet", *extra]
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1")
    t = time.perf_counter()
    res = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if res.returncode:
        raise SystemExit(f"roa train at d = {dim} in {tree} failed:\n{res.stderr[-2000:]}")
    m = json.loads((out / "metrics.json").read_text())
    query = ("import sys, time, numpy as np, torch; torch.set_num_threads(1); "
             "from sampling.systems import load_with_labeller; m = load_with_labeller(sys.argv[1]); s = m.system; "
             "z = np.random.default_rng(0).uniform(s.lower, s.upper, (100000, s.dim)); m.stable_proba(z[:1000]); "
             "t = time.perf_counter(); m.stable_proba(z); print(len(z) / (time.perf_counter() - t))")
    q = subprocess.run([sys.executable, "-c", query, str(out / "model.pt")], cwd=tree, env=env, capture_output=True,
                       text=True, check=True)
    band, uni = m["test"]["band"], m["test"]["uniform"]
    return {"dimension": dim, "wall_s": wall, "band": band["at_0.5"]["accuracy"],
            "uniform": uni["at_0.5"]["accuracy"],
            "band_stable_recall": 1 - band["at_0.5"]["false_unstable_rate"],
            "uniform_stable_recall": 1 - uni["at_0.5"]["false_unstable_rate"],
            "verified_band": band["verified"]["fraction_verified"],
            "verified_uniform": uni["verified"]["fraction_verified"],
            "threshold": m["threshold"]["threshold"] if isinstance(m["threshold"], dict) else m["threshold"],
            "band_false_stable_bound": band["at_threshold"]["false_stable_upper_95"],
            "simulations": m["labels_used"], "training_points": m.get("training_points", m["labels_used"]),
            "rounds": m.get("rounds"), "stopped": m.get("stopped"),
            "queries_per_s": float(q.stdout.strip().splitlines()[-1])}


def roa_train_table(args) -> None:
    """``--roa-train``: the README's command per dimension, this tree and ``--compare REV`` side by side."""
    import subprocess
    import tempfile

    dims = [int(v) for v in args.dims.split(",")]
    bad = sorted(set(dims) - set(TRAIN_CASES))
    if bad:
        raise SystemExit(f"--roa-train knows dimensions {sorted(TRAIN_CASES)}, not {bad}")
    with tempfile.TemporaryDirectory(prefix="bench-dim-") as tmp:
        trees = [("this tree", ROOT)]
        if args.compare:
            rev = subprocess.run(["git", "rev-parse", "--short", args.compare], cwd=ROOT, capture_output=True,
                                 text=True, check=True).stdout.strip()
            wt = Path(tmp) / "compare"
            subprocess.run(["git", "worktree", "add", "--detach", str(wt), rev], cwd=ROOT, capture_output=True,
                           check=True)
            trees.append((rev, wt))
        results = {}
        try:
            for name, tree in trees:
                for dim in dims:
                    work = Path(tmp) / name.replace(" ", "-")
                    work.mkdir(exist_ok=True)
                    r = roa_train_run(tree, dim, work, tuple(args.train_args.split()) if name == "this tree" else ())
                    results[(name, dim)] = r
                    print(f"  {name}, d = {dim}: band {100 * r['band']:.2f} % in {r['wall_s']:.0f} s", flush=True)
        finally:
            if args.compare:
                subprocess.run(["git", "worktree", "remove", "--force", str(wt)], cwd=ROOT, capture_output=True)
    pct = lambda v: f"{100 * v:.2f} %"  # noqa: E731
    rows = [("band accuracy (+-2 % of the domain)", "band", pct), ("uniform accuracy", "uniform", pct),
            ("band stable points called stable", "band_stable_recall", pct),
            ("uniform stable points called stable", "uniform_stable_recall", pct),
            ("verified: band sent to the solver", "verified_band", pct),
            ("verified: uniform sent to the solver", "verified_uniform", pct),
            ("conservative threshold", "threshold", lambda v: f"{v:.3f}"),
            ("band false-stable bound at it (95 %)", "band_false_stable_bound", pct),
            ("wall time of roa train [s]", "wall_s", lambda v: f"{v:.0f}"),
            ("simulations (labels budget)", "simulations", str), ("training points", "training_points", str),
            ("queries/s, one thread (stable_proba)", "queries_per_s", lambda v: f"{v:,.0f}")]
    cols = [(name, d) for d in dims for name, _ in trees]
    w = 40
    print(f"\nroa train --case CASE --out DIR (defaults), {', '.join(f'd = {d}: {TRAIN_CASES[d][0]}' for d in dims)}")
    print(f"{'':{w}s}" + "".join(f"{f'd={d} {n}':>22s}" for n, d in cols))
    for label, key, fmt in rows:
        print(f"{label:{w}s}" + "".join(f"{fmt(results[c][key]):>22s}" for c in cols))
    if args.json:
        Path(args.json).write_text(json.dumps([{"tree": n, **results[(n, d)]} for n, d in cols], indent=2))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default=str(ROOT / "cases" / "five_strings.toml"))
    ap.add_argument("--dims", default="4,6,8,12", help="state dimensions 2 (k + 1), k = WT equivalents")
    ap.add_argument("--budget", type=int, default=3000, help="training labels per dimension")
    ap.add_argument("--batch-size", type=int, default=300)
    ap.add_argument("--n-val", type=int, default=2000, help="uniform validation points")
    ap.add_argument("--n-val-band", type=int, default=500, help="band validation points")
    ap.add_argument("--label-points", type=int, default=1000, help="points timed for labels/s")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reverse-rtol", type=float, default=None, help="rtol = atol of the reverse-time runs")
    ap.add_argument("--uniform-max", type=int, default=24000, help="largest uniform sample (doubling from the budget)")
    ap.add_argument("--islands", action="store_true", help="islands on 2-D/3-D slices at dimension 8")
    ap.add_argument("--roa-train", action="store_true", help="the README's roa train per dimension (see above)")
    ap.add_argument("--compare", default=None, metavar="REV", help="with --roa-train: also run commit REV's code")
    ap.add_argument("--train-args", default="", metavar="ARGS",
                    help="with --roa-train: more roa train options for this tree's runs (e.g. '--lookahead 0.3')")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.roa_train:
        roa_train_table(args)
        return

    d = read_case_dict(args.case)
    desc = parse_description(d, Path(args.case).name)
    n_strings = sum(p.string for p in desc.ports)
    others = desc.n_ports - n_strings
    results = []
    for dim in (int(v) for v in args.dims.split(",")):
        k = dim // 2 - others
        if dim % 2 or not 1 <= k <= n_strings:
            raise SystemExit(f"dimension {dim} needs {k} WT equivalents; the case has {n_strings} strings")
        t = time.perf_counter()
        r = run_dimension(args.case, k, n_strings, args)
        r["seconds"]["total"] = time.perf_counter() - t
        results.append(r)
        print(f"  dimension {dim} done in {r['seconds']['total']:.0f} s: {r['labels_per_s']:.0f} labels/s, "
              f"validation accuracy uniform / band: active {100 * r['al_final']['uniform']:.2f} / "
              f"{100 * r['al_final']['band']:.2f} %, uniform sample {100 * r['uniform_final']['uniform']:.2f} / "
              f"{100 * r['uniform_final']['band']:.2f} %", flush=True)

    print(f"\n{Path(args.case).name}, tlroa, budget {args.budget}, batch {args.batch_size}, seed {args.seed}, "
          f"validation {args.n_val} uniform + {args.n_val_band} band points")
    rows = [
        ("state dimension", lambda r: r["dimension"]),
        ("WT equivalents", lambda r: r["equivalents"]),
        ("labels/s", lambda r: f"{r['labels_per_s']:.0f}"),
        ("stable share of the domain", lambda r: f"{100 * r['stable_fraction']:.2f} %"),
        ("AL labels used / rounds", lambda r: f"{r['labels_used']}/{r['al_rounds']}"),
        ("AL val. acc. uniform [%]", lambda r: f"{100 * r['al_final']['uniform']:.2f}"),
        ("uniform val. acc. uniform [%]", lambda r: f"{100 * r['uniform_final']['uniform']:.2f}"),
        ("AL val. acc. band [%]", lambda r: f"{100 * r['al_final']['band']:.2f}"),
        ("uniform val. acc. band [%]", lambda r: f"{100 * r['uniform_final']['band']:.2f}"),
        ("labels to 99 % uniform: AL", lambda r: _fmt(r["uniform99"]["active"])),
        ("  uniform sample", lambda r: _fmt(r["uniform99"]["uniform"]) if r["uniform99"]["uniform"] else f"> {args.uniform_max}"),
        ("  ratio", lambda r: _fmt(r["uniform99"]["ratio"])),
        ("labels to 95 % band: AL", lambda r: _fmt(r["band95"]["active"])),
        ("  uniform sample", lambda r: _fmt(r["band95"]["uniform"]) if r["band95"]["uniform"] else f"> {args.uniform_max}"),
        ("  ratio", lambda r: _fmt(r["band95"]["ratio"])),
        ("AL labels to uniform's final band acc.", lambda r: _fmt(r["reach_uniform_final_band"]["labels"])),
        ("  fraction of budget (goal d=8: <= 0.1)", lambda r: _fmt(r["reach_uniform_final_band"]["fraction_of_budget"])),
        ("uniform labels to AL's final uniform acc.", lambda r: _fmt(r["uniform_to_al_uniform"]["labels"])
         if r["uniform_to_al_uniform"]["labels"] else f"> {args.uniform_max}"),
        ("  AL labels / uniform labels", lambda r: _fmt(r["uniform_to_al_uniform"]["ratio_al_to_uniform"])),
        ("uniform labels to AL's final band acc.", lambda r: _fmt(r["uniform_to_al_band"]["labels"])
         if r["uniform_to_al_band"]["labels"] else f"> {args.uniform_max}"),
        ("  AL labels / uniform labels", lambda r: _fmt(r["uniform_to_al_band"]["ratio_al_to_uniform"])),
        ("AL labels to uniform@max's uniform acc.", lambda r: _fmt(r["al_to_uniform_max_uniform"]["labels"])),
        ("  fraction of uniform@max's labels", lambda r: _fmt(r["al_to_uniform_max_uniform"]["fraction"])),
        ("AL labels to uniform@max's band acc.", lambda r: _fmt(r["al_to_uniform_max_band"]["labels"])),
        ("  fraction of uniform@max's labels", lambda r: _fmt(r["al_to_uniform_max_band"]["fraction"])),
        ("uniform at --uniform-max: unif./band [%]", lambda r: f"{100 * r['uniform_curve'][-1]['val_uniform']['accuracy']:.1f}/"
         f"{100 * r['uniform_curve'][-1]['val_band']['accuracy']:.1f}"),
        ("roa train wall time [s]", lambda r: f"{r['seconds']['run']:.0f}"),
        ("  labelling / training [s]", lambda r: f"{r['seconds']['labelling']:.0f} / {r['seconds']['training']:.0f}"),
    ]
    w = 42
    print(f"{'':{w}s}" + "".join(f"{'d = ' + str(r['dimension']):>12s}" for r in results))
    for name, fn in rows:
        print(f"{name:{w}s}" + "".join(f"{str(fn(r)):>12s}" for r in results))
    for r in results:
        for s in r.get("slices", []):
            print(f"slice {s['slice']:24s} stable components {s['stable']}, islands {s['islands']}, "
                  f"holes {s['holes']}, confirmed by the solver: {s['confirmed']}")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2, default=float))


if __name__ == "__main__":
    main()
