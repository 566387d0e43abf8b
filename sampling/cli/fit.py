"""``roa fit``: a new model from a labelled-data store, without simulating.

    roa fit STORE [--run NAME] [--case seed|CASE.toml] [--seed S] [--epochs E] [--lookahead auto|none|S] --out DIR

``--lookahead`` as ``roa train``'s: "auto" (the default) is what ``roa train`` uses for the
system, "none" none, a duration S [s] at most the label horizon of the run's labels.
"""

from __future__ import annotations

from ..defaults import FINAL_EPOCHS, LOOKAHEAD
from .common import output_dir, positive_int
from .train import lookahead_option, lookahead_within

__all__ = ["add_parser", "run"]


def run(args) -> int:
    """Run ``roa fit``; returns the exit status 0."""
    from solvers.region.labels import label_horizon
    from surrogate.files import atomic_write_json

    from ..refit import fit_from_store, open_store_run

    epochs = positive_int("--epochs", args.epochs)
    lookahead = lookahead_option(args.lookahead)
    r = open_store_run(args.store, args.run, args.case)
    kind, horizon = r.kind, r.horizon
    t = label_horizon(kind, horizon)
    lookahead_within(lookahead, t, f"the label horizon ({t:g} s, the run's {kind} labels)")
    out = output_dir(args.out)
    model, summary = fit_from_store(r.store.read(), r.system, kind=kind, horizon=horizon, seed=args.seed,
                                    epochs=epochs, lookahead=lookahead, ellipsoid=r.ellipsoid)
    model.save(out / "model.pt")
    atomic_write_json(out / "metrics.json", {"store": str(args.store), "run": r.name, "case": r.case.name,
                                              "system": r.system_name, "fingerprint": r.system.fingerprint,
                                              "kind": kind, "horizon_s": horizon,
                                              "lookahead_s": None if model.lookahead_ is None else model.lookahead_[0],
                                              **summary})
    msg = f"fitted on {summary['training_rows']} stored labels ({summary['stable']} stable)"
    if "validation" in summary:
        msg += (f"; accuracy {100 * summary['validation']['accuracy']:.2f} % on the run's "
                f"{summary['validation_rows']} validation rows (uniform points and a band around the boundary "
                "together, so below what uniform points alone would give)")
    print(f"{msg}; wrote {out / 'model.pt'}, metrics.json")
    return 0


def add_parser(subparsers):
    """Register ``fit`` on the ``roa`` sub-command set."""
    f = subparsers.add_parser("fit", help="train a model from a labelled-data store without simulating")
    f.add_argument("store", help="the labelled-data store (a zarr directory written by roa train)")
    f.add_argument("--run", default=None, help="the run's group (default: the store's only run)")
    f.add_argument("--case", default=None, help="'seed' or a case TOML (default: the one the run recorded)")
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--epochs", type=int, default=FINAL_EPOCHS)
    f.add_argument("--lookahead", default="auto", metavar="S",
                   help="the model reads each point as the state S seconds after it, S at most the label horizon "
                        f"('none': the point; default 'auto': {LOOKAHEAD} s, as roa train)")
    f.add_argument("--out", required=True, help="output directory")
    f.set_defaults(func=run)
    return f
