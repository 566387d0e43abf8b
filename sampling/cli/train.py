"""``roa train``: the stability surrogate of a case by active learning.

    roa train --case seed|CASE.toml [--system pre-fault|post-fault] [--budget N] [--batch-size B] [--baseline]
              [--along auto|none|T1,T2,...] [--lookahead auto|none|S] [--replay R] [--no-screen]
              [--executor local|processes[=N]|dask[=ADDRESS]]
              [--store STORE] [--run NAME] --out DIR

``--system post-fault`` trains the surrogate of the case's post-fault plant
(:func:`sampling.systems.system_for_case`: t = 0 at clearing, the domain of
:func:`solvers.fault_scenario`), by default with the ``roa`` label (settles after clearing); its
``model.pt`` is what ``roa cct`` classifies the fault-on trajectory with.

``--along`` times and ``--lookahead`` may not exceed the label horizon (``--horizon``, or
``--roa-horizon`` for roa labels), ``--replay`` not ``--budget`` (:func:`_within_the_run`).

Every labelled point goes to the store as its batch finishes; a killed run started again resumes
from the round checkpoint and reads back the labels the store holds instead of simulating them.
"""

from __future__ import annotations

from pathlib import Path

from solvers.plant.engines import ENGINES
from solvers.region.labels import KINDS, label_horizon

from ..defaults import (
    ALONG_MAX_DIM, CONFIDENCE, DEFAULT_BATCH, DEFAULT_BUDGET, DEFAULT_KIND, FINAL_EPOCHS, HIGH_DIM, HIGH_DIM_BATCH,
    HIGH_DIM_FINAL_EPOCHS, LOOKAHEAD, MAX_FALSE_STABLE, ROUND_EPOCHS, SYSTEMS,
)
from ..training import TEST_POINTS, VERIFY_MAX_ERROR
from .common import CLIError, add_executor_option, executor_spec, output_dir, positive_int, seed
from .common import horizon as check_horizon

__all__ = ["add_parser", "run", "lookahead_option", "lookahead_within"]


def run(args) -> int:
    """Run ``roa train``; returns the exit status 0."""
    from solvers import resolve_case

    from ..executors import open_executor
    from ..training import train_case

    case = resolve_case(args.case)
    budget = positive_int("--budget", args.budget)
    batch = None if args.batch_size is None else positive_int("--batch-size", args.batch_size)
    if args.final_epochs is not None:
        positive_int("--final-epochs", args.final_epochs)
    positive_int("--test-points", args.test_points)
    positive_int("--round-epochs", args.round_epochs)
    seed(args.seed)
    if not 0 < args.max_false_stable < 1:
        raise CLIError("--max-false-stable must lie in (0, 1)")
    if not 0 <= args.confidence < 1:
        raise CLIError("--confidence must lie in [0, 1) (0: the validation rate alone)")
    if not 0 <= args.verify_max_error < 1:
        raise CLIError("--verify-max-error must lie in [0, 1)")
    if args.baseline and args.no_baseline:
        raise CLIError("--baseline and --no-baseline contradict each other")
    check_horizon(args.horizon)
    if args.roa_horizon is not None:
        check_horizon(args.roa_horizon, "--roa-horizon")
        if (args.kind or DEFAULT_KIND[args.system]) != "roa":
            raise CLIError("--roa-horizon is the label horizon of --kind roa; --kind tlroa labels within --horizon")
    along = _along(args.along)
    lookahead = lookahead_option(args.lookahead)
    if args.replay is not None and not 0 < args.replay < float("inf"):
        raise CLIError(f"--replay must be a positive number, got {args.replay}")
    _within_the_run(args, case, budget, along, lookahead)
    out = output_dir(args.out)
    spec = args.case if args.case == "seed" else str(Path(args.case).resolve())
    with open_executor(executor_spec(args)) as ex:
        res = train_case(
            case, args.system, kind=args.kind, horizon=args.horizon, roa_horizon=args.roa_horizon, case_spec=spec,
            out=out, budget=budget,
            batch_size=batch, seed=args.seed, baseline=args.baseline, progress=not args.quiet,
            final_epochs=args.final_epochs, round_epochs=args.round_epochs, max_false_stable=args.max_false_stable,
            confidence=args.confidence, verify_max_error=args.verify_max_error, test_points=args.test_points,
            executor=ex, store=args.store, run_name=args.run, engine=args.engine, along=along,
            replay=args.replay, lookahead=lookahead, screen=not args.no_screen,
        )
    print(res.summary())
    return 0


def _within_the_run(args, case, budget: int, along, lookahead) -> None:
    """Refuse times and ratios past what the run can use (``"auto"`` values are :func:`defaults_for`'s, not checked).

    ``--along`` times and ``--lookahead`` at most the label horizon T (``--horizon``, default the
    case's, for tlroa labels; ``--roa-horizon``, default 10 s, for roa labels): a stable run is in
    A_ini by T, so a state passed later tells nothing of the boundary, and every run would go on to
    T plus the latest along time; the labels follow the flow up to T only, so a look ahead past it
    reads each point where no label looks.  ``--replay`` at most ``--budget``: R counts earlier
    points per new one, a round has at least one new point, so a ratio past the run's labels asks
    for every earlier point, which is what leaving ``--replay`` out does.
    """
    kind = args.kind or DEFAULT_KIND[args.system]
    t = label_horizon(kind, case.horizon if args.horizon is None else args.horizon, args.roa_horizon)
    src = "--roa-horizon" if kind == "roa" else "--horizon"
    bound = f"the label horizon ({t:g} s, {src})"
    if isinstance(along, list) and max(along) > t:
        raise CLIError(f"--along times must not exceed {bound}, got {max(along):g} s: a stable run is in A_ini by "
                       f"then, and every run would go on to the horizon plus the latest time")
    lookahead_within(lookahead, t, bound)
    if args.replay is not None and args.replay > budget:
        raise CLIError(f"--replay must not exceed --budget ({budget}), got {args.replay:g}: that many earlier points "
                       "per new one replays them all; leave --replay out to fit every round on all points")


def lookahead_option(text):
    """``--lookahead`` (of ``roa train`` and ``roa fit``): "auto" (the default), "none", or a positive duration [s]."""
    return _seconds("--lookahead", text, many=False)


def lookahead_within(lookahead, t: float, bound: str) -> None:
    """Refuse a ``--lookahead`` duration past the label horizon ``t`` [s] (``bound`` names it): the labels
    follow the flow up to the horizon only ("auto" and "none" pass)."""
    if isinstance(lookahead, float) and lookahead > t:
        raise CLIError(f"--lookahead must not exceed {bound}, got {lookahead:g} s: the labels follow the flow up to "
                       "the horizon only")


def _along(text):
    """``--along``: "auto" (the default), "none", or comma-separated positive times [s]."""
    return _seconds("--along", text, many=True)


def _seconds(option: str, text, *, many: bool):
    """An option that takes "auto", "none", or positive times [s]: one, or comma-separated where ``many``."""
    if text is None or text == "auto":
        return "auto"
    if text == "none":
        return None
    what = "comma-separated times in seconds" if many else "a duration in seconds"
    try:
        times = [float(v) for v in (text.split(",") if many else [text])]
    except ValueError:
        raise CLIError(f"{option} must be 'auto', 'none' or {what}, got {text!r}") from None
    if not all(0 < v < float("inf") for v in times):
        raise CLIError(f"{option} times must be positive and finite seconds, got {text!r}" if many else
                       f"{option} must be a positive, finite duration in seconds, got {text!r}")
    return times if many else times[0]


def add_parser(subparsers):
    """Register ``train`` on the ``roa`` sub-command set."""
    tr = subparsers.add_parser("train", help="train the stability surrogate by active learning")
    tr.add_argument("--case", default="seed", help="'seed' or a case TOML file")
    tr.add_argument("--budget", type=int, default=DEFAULT_BUDGET, help="training labels (forward runs + reverse runs)")
    tr.add_argument("--batch-size", type=int, default=None,
                    help=f"labels per round (default {DEFAULT_BATCH}, {HIGH_DIM_BATCH} from dimension {HIGH_DIM} on)")
    tr.add_argument("--system", choices=SYSTEMS, default="pre-fault",
                    help="the steady plant or the post-fault plant of the case's [fault]")
    tr.add_argument("--kind", choices=KINDS, default=None,
                    help="label (default: tlroa; roa for --system post-fault)")
    tr.add_argument("--horizon", type=float, default=None,
                    help="T [s]: the tlroa labels' horizon and the reverse runs' (default: the case's)")
    tr.add_argument("--roa-horizon", type=float, default=None,
                    help="--kind roa: the labels settle within it [s] (default 10)")
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--max-false-stable", type=float, default=MAX_FALSE_STABLE,
                    help="target false-stable rate of the conservative threshold")
    tr.add_argument("--confidence", type=float, default=CONFIDENCE,
                    help="probability that the target holds on fresh points (0: on the validation points)")
    tr.add_argument("--test-points", type=int, default=TEST_POINTS, help="fresh uniform points for the test metrics")
    tr.add_argument("--final-epochs", type=int, default=None,
                    help=f"epochs of the last, longer fit (default {FINAL_EPOCHS}, {HIGH_DIM_FINAL_EPOCHS} from "
                         f"dimension {HIGH_DIM} on)")
    tr.add_argument("--round-epochs", type=int, default=ROUND_EPOCHS, help="epochs of each warm-started round's fit")
    tr.add_argument("--baseline", action="store_true",
                    help="also train the uniform-sampling baseline at the same label counts (slower)")
    tr.add_argument("--no-baseline", action="store_true", help="no baseline (the default; kept for old scripts)")
    tr.add_argument("--verify-max-error", type=float, default=VERIFY_MAX_ERROR,
                    help="share of band validation points allowed wrong when choosing the verification margin")
    tr.add_argument("--along", default="auto", metavar="TIMES",
                    help="also label the states each run passes at these times [s], at most the label horizon "
                         "(comma-separated; 'none'; "
                         f"default 'auto': six over the first 0.15 s at dimensions {HIGH_DIM} to {ALONG_MAX_DIM})")
    tr.add_argument("--lookahead", default="auto", metavar="S",
                    help="the surrogate reads each point as the plant's state S seconds after it, S at most the label "
                         "horizon ('none': the point; "
                         f"default 'auto': {LOOKAHEAD} s)")
    tr.add_argument("--no-screen", action="store_true",
                    help="no screen: every query pays the look ahead (the screen, a network on the point itself "
                         "distilled from the model, answers for it where it is sure; a few seconds to train)")
    tr.add_argument("--replay", type=float, default=None, metavar="R",
                    help="fit each round on its new points and at most R times as many earlier ones, R at most "
                         "--budget (default: all)")
    tr.add_argument("--quiet", action="store_true", help="no progress bars")
    tr.add_argument("--engine", choices=ENGINES, default=None,
                    help="the plant's engine (the same labels; default WPP_ROA_RHS, else fused; compiled pays off "
                         "from a few hundred thousand labels)")
    add_executor_option(tr)
    tr.add_argument("--store", default=None, help="labelled-data store (zarr; default OUT/labels.zarr)")
    tr.add_argument("--run", default=None, help="the run's group in the store (default KIND-THORIZON-seedSEED)")
    tr.add_argument("--out", required=True, help="output directory (resumes a run found there)")
    tr.set_defaults(func=run)
    return tr
