"""``roa cct``: stable clearing windows and critical clearing time of a case's fault.

    roa cct --case seed|CASE.toml --model MODEL [--verify] [--t-max S] [--resolution S]
            [--threshold P] [--executor local|processes[=N]|dask[=N|ADDRESS]] [--out DIR]

Classifies the fault-on trajectory every 1 ms with a surrogate of the post-fault plant
(``roa train --system post-fault``), refines each change of class on the trajectory and prints
the windows and the CCT (:func:`sampling.cct.run_cct`).  ``--verify`` puts the ground truth
beside it (:func:`solvers.faults.clearing.clearing_windows`, and the surrogate-guided confirmation with
its number of simulations).  ``--out`` writes the paper's Fig. 8 (``fault_trajectory.png``),
Fig. 9 (``clearing_traces.png``) and the summary (``cct.txt``).  ``--executor`` says where the
ground-truth scan's post-fault simulations run.
"""

from __future__ import annotations

import argparse

from .common import add_executor_option, executor_spec, output_dir

__all__ = ["add_parser", "run"]


def run(args) -> int:
    """Run ``roa cct``; returns the exit status 0.

    Raises
    ------
    ValueError (CaseError among them), OSError
        For bad input (a case without a fault, a model of another system, bad times): the
        ``roa`` entry point reports them in one line with exit status 2.
    """
    from solvers import fault_scenario, resolve_case

    from ..cct import load_post_fault_model, run_cct
    from ..executors import open_executor

    scenario = fault_scenario(resolve_case(args.case))
    model = load_post_fault_model(args.model, scenario)
    out = None if args.out is None else output_dir(args.out)
    with open_executor(executor_spec(args)) as ex:
        res = run_cct(model, scenario, args.t_max, out=out, verify=args.verify, resolution=args.resolution,
                      threshold=args.threshold, executor=ex, progress=True)
    print(res.text)
    if res.files:
        print(f"wrote {', '.join(str(f) for f in res.files)}")
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``cct`` on the ``roa`` sub-command set."""
    p = subparsers.add_parser(
        "cct", help="clearing windows and CCT of a case's fault from a post-fault surrogate",
        description="Classify the fault-on trajectory with a surrogate of the post-fault plant, refine each "
        "change of class, print the stable clearing windows and the CCT; optionally the ground truth beside it.",
    )
    p.add_argument("--case", default="seed", help="'seed' or a case TOML file with a [fault] table")
    p.add_argument("--model", required=True, help="model.pt of roa train --system post-fault")
    p.add_argument("--verify", action="store_true",
                   help="also the ground-truth scan and the surrogate-guided confirmation (simulations)")
    p.add_argument("--t-max", type=float, default=1.2, help="largest clearing time [s]")
    p.add_argument("--resolution", type=float, default=0.01, help="grid of the ground-truth scan [s] (--verify)")
    p.add_argument("--threshold", type=float, default=0.5, help="P(stable) from which a clearing time is stable")
    p.add_argument("--out", default=None, help="directory for Figs. 8-9 and cct.txt")
    add_executor_option(p)  # where the ground-truth scan of --verify runs
    p.set_defaults(func=run)
    return p
