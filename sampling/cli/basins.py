"""``roa basins``: which attractor each state reaches, and each basin's share, for a problem file.

    roa basins PROBLEM.py [--points N] [--seed S] [--from POINTS.npy|POINTS.csv]
               [--study | --learn BUDGET | --model MODEL.pt] [--executor SPEC] --out DIR

``PROBLEM.py`` defines the system, its templates and horizon (:func:`solvers.load_problem`; the
shipped ones are ``cases/basins/*.py``).  Writes ``basins.csv`` (each attractor's basin stability
and standard error), ``attractors.csv`` (each attractor's kind, period and a state on it),
``labels.csv`` (each point and its attractor), ``basins.png`` and ``basins.json`` (the settings and
the figures); with ``--study``, the file's ``system_at``, ``parameter`` and ``values``:
``study.csv`` and ``study.png``, the shares over the parameter.  With ``--learn BUDGET``, a basin
surrogate is trained by active learning on ``BUDGET`` labels (:func:`sampling.basin_learning.learn_basins`)
and answers for the points, the solver where it is unsure: ``model.pt``, ``learning.json`` (its
rounds and test scores), ``checkpoints/`` (each round's labels and model: a killed run started
again with the same command resumes after its last finished round), ``slice.png`` (its basins on
the plane of the first two coordinates the points vary in), and ``basins.csv`` / ``labels.csv``
from its verified answers.  With ``--model``, a surrogate trained so answers (the solver where it
is unsure, its attractors named by the templates the model records): ``answers.json``,
``slice.png``, ``basins.csv`` and ``labels.csv``.  All tables read with ``pandas.read_csv``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from .common import CLIError, add_executor_option, executor_spec, output_dir, positive_int, seed

__all__ = ["add_parser", "run"]


def run(args) -> int:
    """Run ``roa basins``; returns the exit status 0."""
    from solvers import basin_stability, load_problem
    from solvers.region.basin_plots import plot_basin_study, plot_basins

    from ..executors import open_executor
    from .query import read_points

    positive_int("--points", args.points)
    seed(args.seed)
    problem = load_problem(args.problem)
    out = output_dir(args.out)
    if args.from_points is None:
        z = problem.sample(args.points, args.seed)
    else:
        z = read_points(Path(args.from_points), problem.system.names)
        if z.shape[1] != problem.system.dim:
            raise CLIError(f"--from {args.from_points}: points of {z.shape[1]} coordinates, the system has "
                           f"{problem.system.dim}")
    if args.study and problem.system_at is None:
        raise CLIError(f"--study: {args.problem} defines no system_at, parameter and values")
    chosen = [o for o, v in (("--study", args.study), ("--learn", args.learn is not None),
                                ("--model", args.model is not None)) if v]
    if len(chosen) > 1:
        raise CLIError(f"{' and '.join(chosen)}: choose one")
    if args.learn is not None or args.model is not None:
        if args.learn is not None:
            positive_int("--learn", args.learn)
        return _surrogate(args, problem, z, out)
    t0 = time.perf_counter()
    with open_executor(executor_spec(args)) as ex:
        labels = problem.labels(z, executor=ex)
        study = problem.study(z, executor=ex) if args.study else None
    seconds = time.perf_counter() - t0
    table = basin_stability(labels)
    table.to_csv(out / "basins.csv")
    labels.attractor_table().to_csv(out / "attractors.csv")
    labels.table().to_csv(out / "labels.csv")
    plot_basins(labels, title=f"{problem.system.name}: {len(z)} points").savefig(out / "basins.png", dpi=110)
    summary = {"problem": str(args.problem), "system": problem.system.name, "points": len(z), "seed": args.seed,
               "seconds": round(seconds, 2), "settings": labels.settings,
               "basins": {str(k): {"share": float(s), "standard_error": float(e)} for k, s, e in
                          zip(table.columns["attractor"], table.columns["share"], table.columns["standard_error"])}}
    written = ["basins.csv", "attractors.csv", "labels.csv", "basins.png"]
    if study is not None:
        study.to_csv(out / "study.csv")
        plot_basin_study(study, title=f"{problem.system.name}: basin stability over {problem.parameter}").savefig(
            out / "study.png", dpi=110)
        written += ["study.csv", "study.png"]
    (out / "basins.json").write_text(json.dumps(summary, indent=2, default=str))
    print(table)
    for a in labels.attractors:
        print(f"  {a.name}: {a.describe()}")
    print(f"{len(z)} points in {seconds:.1f} s; wrote {', '.join(str(out / w) for w in written + ['basins.json'])}")
    return 0


def _surrogate(args, problem, z, out) -> int:
    """``--learn`` (train a basin surrogate) or ``--model`` (load one): its verified answers for ``z``, written."""
    import numpy as np

    from solvers import basin_stability
    from solvers.ode.tables import Table
    from surrogate.basin_model import BasinSurrogate
    from surrogate.basin_slices import basin_slice, plot_basin_slice
    from surrogate.model_file import SystemMismatch

    from ..basin_learning import BasinLabeller, learn_basins
    from ..executors import open_executor
    from ..locks import output_lock

    t0 = time.perf_counter()
    learning = None
    with open_executor(executor_spec(args)) as ex:
        if args.learn is not None:
            # one run per --out: a second would resume the first's checkpoints mid-run
            with output_lock(out, CLIError):
                try:
                    learning = learn_basins(problem, budget=args.learn, seed=args.seed, executor=ex,
                                            checkpoints=out / "checkpoints", progress=print)
                except ValueError as exc:
                    raise CLIError(f"--learn: {exc}") from None
            model, labeller = learning.model, learning.labeller
        else:
            try:
                model = BasinSurrogate.load(args.model, problem.system)
            except SystemMismatch as exc:
                raise CLIError(f"--model: {exc}") from None
            except (OSError, ValueError) as exc:
                raise CLIError(f"--model {args.model}: {exc}") from None
            labeller = BasinLabeller(problem, ex, known=model.metadata_.get("templates"))
        ans = model.answer(z, verify=labeller, out_of_domain="ignore")
    seconds = time.perf_counter() - t0
    kinds = {**model.metadata_.get("attractors", {}), **labeller.attractors}
    table = basin_stability(ans.label, kinds)
    table.to_csv(out / "basins.csv")
    cols = {n: z[:, i] for i, n in enumerate(problem.system.names)}
    cols.update(attractor=ans.label, top_probability=ans.proba.max(1), verified=ans.verified)
    Table(cols, {n: u for n, u in zip(problem.system.names, problem.system.units) if u != "-"}).to_csv(
        out / "labels.csv")
    written = ["learning.json" if learning else "answers.json", "basins.csv", "labels.csv"]
    if problem.system.dim >= 2:  # the plane of the first two coordinates the points vary in
        vary = [i for i in range(z.shape[1]) if problem.sample_upper[i] > problem.sample_lower[i]]
        vary += [i for i in range(z.shape[1]) if i not in vary]
        centre = (problem.sample_lower + problem.sample_upper) / 2
        sl = basin_slice(model, centre, vary[0], vary[1])
        plot_basin_slice(sl, title=f"{problem.system.name}: surrogate of {len(model.classes_)} attractors, "
                                   f"{model.metadata_['training']['n_train']} labels").savefig(out / "slice.png", dpi=110)
        written.append("slice.png")
    summary = {"problem": str(args.problem), "system": problem.system.name, "points": len(z), "seed": args.seed,
               "seconds": round(seconds, 2), **(learning.summary() if learning else {"model": str(args.model)}),
               "answers": {"sent_to_solver": float(ans.verified.mean()), "shares": ans.shares()}}
    (out / written[0]).write_text(json.dumps(summary, indent=2, default=float))
    if learning:
        model.save(out / "model.pt")
        written.insert(0, "model.pt")
    print(table)
    if learning:
        t = learning.test
        print(f"test: accuracy {t['accuracy']:.4f}, verified {t['verified_accuracy']:.4f} with {t['sent']:.1%} sent")
    print(f"{len(z)} points answered ({np.mean(ans.verified):.1%} by the solver) in {seconds:.1f} s in all")
    print("wrote " + ", ".join(str(out / w) for w in written))
    return 0


def add_parser(subparsers):
    """Register ``basins`` on the ``roa`` sub-command set."""
    b = subparsers.add_parser("basins", help="which attractor each state reaches; basin stability of a problem file")
    b.add_argument("problem", help="a Python file defining the system, its templates and horizon")
    b.add_argument("--points", type=int, default=2000, help="points drawn from the problem's sample box")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--from", dest="from_points", default=None, help="label these points instead (.npy or .csv)")
    b.add_argument("--study", action="store_true", help="basin stability at each of the file's parameter values")
    b.add_argument("--learn", type=int, default=None, metavar="BUDGET",
                   help="train a basin surrogate on BUDGET labels by active learning; it answers for the points")
    b.add_argument("--model", default=None, help="a basin surrogate (model.pt of --learn) answers for the points")
    add_executor_option(b)
    b.add_argument("--out", required=True)
    b.set_defaults(func=run)
