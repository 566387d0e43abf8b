"""``roa study``: clearing times and stability across a plant's operating range, in one batched run.

    roa study STUDY.toml --out DIR [--executor local|processes[=N]|dask[=N|ADDRESS]]

Reads the study file (:mod:`solvers.studies`: the case, the fields that vary, the design and the
clearing-time settings), simulates every point's stable clearing windows and CCT together, and
writes ``study.csv`` (one row per point, units in the header; ``study.parquet`` beside it where
pyarrow is installed), ``cct.png`` (the CCT against one
field, or a map over two) and ``study.txt`` (a summary).  ``--executor`` says where the
post-fault simulations run.  Every finished pass of the scan is kept in ``DIR/passes/``: the
same command after a kill resumes there (a directory of another study's passes is refused).  One
run at a time per ``--out``: a second, while the first runs, is refused (``OUT/.lock``, as ``roa
train``'s).
"""

from __future__ import annotations

import argparse

from .common import CLIError, add_executor_option, executor_spec, output_dir

__all__ = ["add_parser", "run"]


def summary(table) -> str:
    """Plain-text summary of a study table: settings, CCT range, points without an equilibrium, time."""
    import numpy as np

    s = table.study
    cct = np.asarray(table.columns["cct"], float)
    ok = np.isfinite(cct)
    beyond = int(np.sum(table.columns["stable_up_to_t_max"]))
    none = int(np.sum(table.columns["status"] != "ok"))
    lines = [f"study {s.name}: {len(table)} points ({s.design}), varying {', '.join(v.field for v in s.vary)}",
             f"clearing times 0 .. {s.t_max * 1e3:g} ms, grid {s.resolution * 1e3:g} ms, edges to {s.tol * 1e3:g} ms"]
    if ok.any():
        lines.append(f"CCT {cct[ok].min():.1f} .. {cct[ok].max():.1f} ms (median {np.median(cct[ok]):.1f} ms)")
    lines.append(f"stable up to t_max: {beyond} points; no equilibrium: {none} points")
    run = np.asarray(table.columns["status"]) == "ok"  # the points simulated
    if "stable_share" in table.columns and run.any():
        sh = np.asarray(table.columns["stable_share"], float)[run]
        lines.append(f"stable share of the domain ({s.share_kind}, {s.share_n} points each): {sh.min():.3f} .. "
                     f"{sh.max():.3f}")
    if s.profile is not None and run.any():
        p, m = s.profile, np.asarray(table.columns["ride_through_margin"], float)[run]
        rides = int(sum(table.columns["rides_through"][k] is True for k in np.nonzero(run)[0]))
        lines.append(f"ride-through (dip to {p.retained_voltage:g} for {p.duration * 1e3:g} ms, recovery "
                     f"{p.recovery * 1e3:g} ms): {rides} of {int(run.sum())} "
                     f"points ride through; margin {m.min():.4g} .. {m.max():.4g} x its times")
    lines.append(f"{int(np.sum(table.columns['n_simulations'])):,} post-fault simulations in {table.seconds:.1f} s")
    return "\n".join(lines)


def run(args) -> int:
    """Run ``roa study``; returns the exit status 0.

    Raises
    ------
    ValueError (CaseError among them), OSError
        For a bad study file, a field that does not exist, a value the model does not allow, a
        study too large: the ``roa`` entry point reports them in one line with exit status 2.
    """
    from solvers.studies import load_study

    spec = load_study(args.study)
    out = output_dir(args.out)
    from ..locks import output_lock

    with output_lock(out, CLIError):  # one run per --out: a second would mix its passes and tables with the first's
        return _run(args, spec, out)


def _run(args, spec, out) -> int:
    """Run the study into ``out`` (its lock held): the table, the chart and the summary."""
    from solvers.studies import plot_cct, study

    from ..cct import _LazyBar
    from ..executors import open_executor

    bar = _LazyBar("post-fault runs", "run")
    try:
        with open_executor(executor_spec(args)) as ex:
            table = study(spec, executor=ex, progress=bar, checkpoint=out / "passes")
    finally:
        bar.close()
    files = [table.to_csv(out / "study.csv"), out / "cct.png", out / "study.txt"]
    plot_cct(table, out / "cct.png")
    text = summary(table)
    try:
        files.insert(1, table.to_parquet(out / "study.parquet"))
    except ImportError as exc:
        text += f"\nstudy.parquet not written: {exc}"
    (out / "study.txt").write_text(text + "\n")
    print(text)
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``study`` on the ``roa`` sub-command set."""
    p = subparsers.add_parser(
        "study", help="clearing windows and CCT across an operating range (a study file), in one batched run",
        description="Vary fields of a case over a grid or a Sobol design, simulate every point's stable clearing "
        "windows and CCT together, write the table (CSV) and a chart.",
    )
    p.add_argument("study", help="study TOML file (solvers.studies)")
    p.add_argument("--out", required=True, help="directory for study.csv, cct.png and study.txt")
    add_executor_option(p)
    p.set_defaults(func=run)
    return p
