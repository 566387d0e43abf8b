"""The ``roa`` command.

    roa tlroa --case seed|CASE.toml [--n-initial N] [--horizon T] --out DIR
    roa train --case seed|CASE.toml [--budget N] [--batch-size B] --out DIR
    roa query MODEL POINTS.csv|POINTS.npy [--out FILE.csv|FILE.npy]
    roa slice MODEL --normal 1,1,1,1 --intercept 30 [--resolution N] --out FIG.png

Bad paths, files and options end with a one-line ``roa: error: ...`` and exit status 2, never a
traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

__all__ = ["main", "resolve_case", "build_parser", "CLIError"]

DEFAULT_BUDGET = 20000
DEFAULT_BATCH = 1000
#: Hidden layers of each ensemble member trained by ``roa train``: wide enough for the seed case's
#: boundary band (97.6 % vs 96.5 % with 32 units on the same 26k labels), still > 1.5 M queries/s.
TRAIN_HIDDEN = (48, 48, 48)
FINAL_EPOCHS = 150


class CLIError(Exception):
    """An error to report in one line."""


def resolve_case(spec: str):
    """``"seed"`` or a TOML path -> PlantCase."""
    from solvers.cases import load_case, seed_case

    if spec == "seed":
        return seed_case()
    p = Path(spec)
    if not p.exists():
        raise CLIError(f"case {spec!r} is neither 'seed' nor an existing file")
    return load_case(p)


def _out_dir(path: str) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise CLIError(f"--out {path!r} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    return out


def cmd_tlroa(args) -> int:
    from solvers import PlantSystem, lyapunov_ellipsoid, reverse_time_tlroa
    from surrogate.plots import plot_ellipsoid_projections, plot_tlroa

    case = resolve_case(args.case)
    horizon = case.horizon if args.horizon is None else args.horizon
    if args.n_initial < 1:
        raise CLIError("--n-initial must be positive")
    out = _out_dir(args.out)
    t0 = time.perf_counter()
    system = PlantSystem(case)
    ell = lyapunov_ellipsoid(system, level=case.level)
    res = reverse_time_tlroa(system, horizon, args.n_initial, ellipsoid=ell, n_samples=args.samples, seed=args.seed)
    elapsed = time.perf_counter() - t0
    in_dom = system.in_domain(torch.as_tensor(res.interior)).numpy()
    summary = {
        "case": case.name,
        "fingerprint": system.fingerprint,
        "equilibrium": dict(zip(system.names, np.round(system.z0, 6).tolist())),
        "jacobian_eigenvalues": [f"{e.real:.4f}{e.imag:+.4f}j" for e in system.eigenvalues],
        "pll_modes_hz": sorted({round(float(abs(e.imag)) / (2 * np.pi), 3) for e in system.eigenvalues}),
        "initial_region_level": ell.level,
        **res.summary(),
        "interior_points_in_domain": int(in_dom.sum()),
        "seconds": round(elapsed, 2),
    }
    np.savez_compressed(
        out / "tlroa.npz", initial=res.initial, boundary=res.boundary, interior=res.interior,
        interior_time=res.interior_time, status=res.status, horizon=res.horizon,
    )
    (out / "tlroa.json").write_text(json.dumps(summary, indent=2))
    fig = plot_tlroa(res, system)
    fig.savefig(out / "tlroa.png", dpi=110)
    fig = plot_ellipsoid_projections(ell, system)
    fig.savefig(out / "initial_region.png", dpi=110)
    for k, v in summary.items():
        print(f"{k:28s} {v}")
    print(f"wrote {out / 'tlroa.png'}, {out / 'initial_region.png'}, {out / 'tlroa.npz'}, {out / 'tlroa.json'}")
    return 0


def _positive_int(name: str, v: int) -> int:
    if v < 1:
        raise CLIError(f"{name} must be a positive integer, got {v}")
    return v


def cmd_train(args) -> int:
    from solvers import PlantSystem, lyapunov_ellipsoid
    from surrogate import StabilitySurrogate

    from .checkpoint import atomic_write_json
    from .learner import ActiveLearner
    from .report import plot_labelled_points, plot_learning_curve, test_metrics

    case = resolve_case(args.case)
    budget = _positive_int("--budget", args.budget)
    batch = _positive_int("--batch-size", args.batch_size)
    _positive_int("--final-epochs", args.final_epochs)
    if not 0 < args.max_false_stable < 1:
        raise CLIError("--max-false-stable must lie in (0, 1)")
    horizon = case.horizon if args.horizon is None else args.horizon
    out = _out_dir(args.out)
    t0 = time.perf_counter()
    system = PlantSystem(case)
    ell = lyapunov_ellipsoid(system, level=case.level)
    template = StabilitySurrogate(system, hidden=TRAIN_HIDDEN, seed=args.seed, out_of_domain="ignore")
    learner = ActiveLearner(
        system, template, horizon=horizon, kind=args.kind, seed=args.seed, workdir=out / "checkpoints",
        ellipsoid=ell, baseline=not args.no_baseline, progress=not args.quiet, final_epochs=args.final_epochs,
    )
    model, history = learner.run(label_budget=budget, batch_size=batch)
    val = learner.validation_
    zv = np.vstack([val["uniform"].z, val["band"].z])
    yv = np.concatenate([val["uniform"].y, val["band"].y])
    cal = model.calibrate(zv, yv, max_false_stable=args.max_false_stable)
    rng = np.random.default_rng([args.seed, 10_000])
    tm = test_metrics(model, learner.label_fn, system.lower, system.upper, rng, n_uniform=args.test_points,
                      n_band=max(200, args.test_points // 10))
    elapsed = time.perf_counter() - t0
    metrics = {
        "case": case.name, "fingerprint": system.fingerprint, "kind": args.kind, "horizon_s": horizon,
        "seed": args.seed, "label_budget": budget, "batch_size": batch,
        "labels_used": history.rounds[-1]["labels_used"], "rounds": len(history.rounds) - 1,
        "stopped": history.stopped, "threshold": cal.to_dict(), "test": tm,
        "history": history.to_dict(), "seconds": round(elapsed, 1),
    }
    model.metadata_["test_metrics"] = tm
    model.save(out / "model.pt")
    atomic_write_json(out / "metrics.json", metrics)
    plot_learning_curve(history, out / "learning_curve.png")
    plot_labelled_points(system, learner.data_["z"], learner.data_["y"], out / "labelled_points.png")
    u, b = tm["uniform"]["at_0.5"], tm["band"]["at_0.5"]
    print(f"case {case.name}: {metrics['labels_used']} labels in {metrics['rounds']} rounds ({history.stopped})")
    print(f"test accuracy  uniform {100 * u['accuracy']:.2f} %  (n = {u['n']}),  "
          f"band {100 * b['accuracy']:.2f} %  (n = {b['n']}, half-width {tm['band_width']:g} of the domain)")
    print(f"false-stable / false-unstable at 0.5: uniform {u['false_stable_rate']:.4f} / {u['false_unstable_rate']:.4f}, "
          f"band {b['false_stable_rate']:.4f} / {b['false_unstable_rate']:.4f}")
    if "at_threshold" in tm["uniform"]:
        uc = tm["uniform"]["at_threshold"]
        print(f"conservative threshold {cal.threshold:.3f} (validation false-stable <= {args.max_false_stable:g}): "
              f"uniform accuracy {100 * uc['accuracy']:.2f} %, false-stable {uc['false_stable_rate']:.4f}")
    if history.baseline:
        bl = history.baseline[-1]
        print(f"uniform baseline at {bl['labels_used']} labels: validation band accuracy "
              f"{100 * bl['val_band']['accuracy']:.2f} %  (active learning {100 * history.rounds[-1]['val_band']['accuracy']:.2f} %)")
    print(f"{elapsed:.0f} s; wrote {out / 'model.pt'}, metrics.json, learning_curve.png, labelled_points.png")
    return 0


def _read_points(path: Path) -> np.ndarray:
    if not path.exists():
        raise CLIError(f"points file {str(path)!r} does not exist")
    try:
        if path.suffix == ".npy":
            z = np.load(path, allow_pickle=False)
        elif path.suffix == ".csv":
            with path.open() as fh:
                first = fh.readline()
            skip = 0
            try:
                [float(v) for v in first.strip().split(",") if v.strip()]
            except ValueError:
                skip = 1
            z = np.loadtxt(path, delimiter=",", skiprows=skip, ndmin=2)
        else:
            raise CLIError(f"points file must be .csv or .npy, got {path.suffix or 'no suffix'!r}")
    except (ValueError, OSError) as exc:
        raise CLIError(f"cannot read points from {str(path)!r}: {str(exc).splitlines()[0]}") from None
    return np.atleast_2d(np.asarray(z, dtype=np.float64))


def cmd_query(args) -> int:
    from surrogate import StabilitySurrogate

    mp = Path(args.model)
    if not mp.exists():
        raise CLIError(f"model file {args.model!r} does not exist")
    model = StabilitySurrogate.load(mp)
    z = _read_points(Path(args.points))
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        p = model.predict_proba(z, out_of_domain=args.out_of_domain)
        u = model.uncertainty(z, out_of_domain="ignore")
    for w in caught:
        print(f"roa: warning: {w.message}", file=sys.stderr)
    stable = p >= (model.threshold_ if model.threshold_ is not None else 0.5)
    table = np.column_stack([z, p, u, stable.astype(float)])
    header = list(model.names_) + ["p_stable", "uncertainty", "stable"]
    if args.out:
        op = Path(args.out)
        if op.suffix == ".npy":
            np.save(op, table)
        elif op.suffix == ".csv":
            np.savetxt(op, table, delimiter=",", header=",".join(header), comments="", fmt="%.10g")
        else:
            raise CLIError(f"--out must end in .csv or .npy, got {args.out!r}")
        print(f"wrote {len(z)} rows to {op}")
    else:
        print(",".join(header))
        for row in table:
            print(",".join(f"{v:.6g}" for v in row))
    return 0


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        raise CLIError(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="roa", description="Region of attraction of converter plants: TLRoA, surrogate, slices.")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    t = sub.add_parser("tlroa", help="reverse-time TLRoA of a case: summary, figures, points")
    t.add_argument("--case", default="seed", help="'seed' or a case TOML file")
    t.add_argument("--n-initial", type=int, default=2000, help="surface points of the initial region")
    t.add_argument("--samples", type=int, default=20, help="interior samples per trajectory")
    t.add_argument("--horizon", type=float, default=None, help="T [s] (default: the case's)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--out", required=True, help="output directory")
    t.set_defaults(func=cmd_tlroa)

    tr = sub.add_parser("train", help="train the stability surrogate by active learning")
    tr.add_argument("--case", default="seed", help="'seed' or a case TOML file")
    tr.add_argument("--budget", type=int, default=DEFAULT_BUDGET, help="training labels (forward runs + reverse runs)")
    tr.add_argument("--batch-size", type=int, default=DEFAULT_BATCH, help="labels per round")
    tr.add_argument("--kind", choices=("tlroa", "roa"), default="tlroa")
    tr.add_argument("--horizon", type=float, default=None, help="T [s] (default: the case's)")
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--max-false-stable", type=float, default=0.01,
                    help="target false-stable rate of the conservative threshold")
    tr.add_argument("--test-points", type=int, default=20000, help="fresh uniform points for the test metrics")
    tr.add_argument("--final-epochs", type=int, default=FINAL_EPOCHS, help="epochs of the last, longer fit")
    tr.add_argument("--no-baseline", action="store_true", help="skip the uniform-sampling baseline")
    tr.add_argument("--quiet", action="store_true", help="no progress bars")
    tr.add_argument("--out", required=True, help="output directory (resumes a run found there)")
    tr.set_defaults(func=cmd_train)

    q = sub.add_parser("query", help="P(stable) and uncertainty of points from a trained model")
    q.add_argument("model", help="model file written by roa train")
    q.add_argument("points", help="points, one per row in analysis coordinates (.csv or .npy)")
    q.add_argument("--out", default=None, help="write the results (.csv or .npy) instead of printing")
    q.add_argument("--out-of-domain", choices=("warn", "raise", "ignore"), default="warn")
    q.set_defaults(func=cmd_query)

    from .cli_slice import add_parser as add_slice

    add_slice(sub)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            raise CLIError("a command is required (tlroa, train, query, slice); see roa --help")
        return args.func(args)
    except CLIError as exc:
        print(f"roa: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"roa: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("roa: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
