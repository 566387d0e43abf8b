"""``roa query``: P(stable) and uncertainty of points from a trained model.

    roa query MODEL POINTS.csv|POINTS.npy [--out FILE.csv|FILE.npy] [--verify [--margin M [M]] [--case CASE]]

Columns: the point, ``p_stable``, ``uncertainty``, ``stable`` and ``stage`` (who answered: 0 the
model's screens, 1 the model, 2 the solver; :meth:`surrogate.StabilitySurrogate.answer`), one pass.

With ``--verify`` the points where the ensemble is unsure (P(stable) within the model's
verification margin below or above its threshold, :mod:`surrogate.verify`) are labelled by the solver, with
the system and labelling the model was trained on (:func:`sampling.systems.load_with_labeller`);
the ``verified`` column says which.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

from .common import CLIError

__all__ = ["add_parser", "run", "read_points"]


def _csv_rows(path: Path, names=None) -> np.ndarray:
    """Rows of a comma-separated file; a first line of the coordinate names is the header."""
    try:
        text = path.read_text(encoding="utf-8-sig")  # a BOM, as spreadsheet programs write it, is accepted
    except UnicodeDecodeError:
        raise CLIError(f"points file {str(path)!r} is not UTF-8 text") from None
    lines = [(n + 1, ln) for n, ln in enumerate(text.splitlines()) if ln.strip()]
    for n, ln in lines[:2]:
        if "," not in ln and (";" in ln or "\t" in ln):
            raise CLIError(f"points file {str(path)!r} line {n}: values must be separated by commas, got {ln.strip()!r}")
    if lines:
        first = [v.strip() for v in lines[0][1].split(",")]
        if names is not None and [v.lower() for v in first] == [str(n).lower() for n in names]:
            lines = lines[1:]  # the header: the model's coordinate names
        elif names is None and not any(_is_number(v) for v in first):
            lines = lines[1:]  # no names to compare with: a line without a number is the header
        elif names is not None and not any(_is_number(v) for v in first):
            raise CLIError(
                f"points file {str(path)!r} line {lines[0][0]}: {lines[0][1].strip()!r} is neither numbers nor the "
                f"header {','.join(map(str, names))}"
            )
    if not lines:
        raise CLIError(f"points file {str(path)!r} holds no points (empty or a header only)")
    rows = []
    for n, ln in lines:
        cells = [v.strip() for v in ln.split(",")]
        if len(cells) == 1 and (";" in ln or "\t" in ln):
            raise CLIError(f"points file {str(path)!r} line {n}: values must be separated by commas, got {ln.strip()!r}")
        bad = [v for v in cells if not _is_number(v)]
        if bad:
            raise CLIError(f"points file {str(path)!r} line {n}: {bad[0]!r} is not a number")
        if rows and len(cells) != len(rows[0]):
            raise CLIError(f"points file {str(path)!r} line {n} has {len(cells)} values, the first row {len(rows[0])}")
        rows.append([float(v) for v in cells])
    return np.array(rows, dtype=np.float64)


def _is_number(text: str) -> bool:
    """A decimal number as a CSV writes it: Python's ``float`` also reads ``1_0`` as 10, which no CSV means."""
    if "_" in text:
        return False
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_points(path: Path, names=None) -> np.ndarray:
    """Points, one per row, from a ``.npy`` file or a ``.csv`` file with an optional header line.

    A header is a first line of the coordinate ``names`` (any case; without ``names``, a first
    line with no number in it); any other line that does not parse is an error naming its
    line, never dropped.  A UTF-8 byte-order mark is accepted.
    """
    if not path.exists():
        raise CLIError(f"points file {str(path)!r} does not exist")
    if path.suffix == ".csv":
        z = _csv_rows(path, names)
    elif path.suffix == ".npy":
        try:
            z = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise CLIError(f"cannot read points from {str(path)!r}: {str(exc).splitlines()[0]}") from None
        if not isinstance(z, np.ndarray):  # an .npz archive under an .npy name
            z.close()
            raise CLIError(f"points file {str(path)!r} is an .npz archive of arrays, not one .npy array")
        if z.dtype.names is not None or not (np.issubdtype(z.dtype, np.number) or z.dtype == bool):
            raise CLIError(f"points file {str(path)!r} must hold a plain numeric array, got dtype {z.dtype}")
        if np.iscomplexobj(z):
            raise CLIError(f"points file {str(path)!r} holds complex numbers ({z.dtype}); coordinates are real")
        if z.ndim not in (1, 2) or z.size == 0:
            raise CLIError(f"points file {str(path)!r} must hold a non-empty (n, dim) array, got shape {z.shape}")
    else:
        raise CLIError(f"points file must be .csv or .npy, got {path.suffix or 'no suffix'!r}")
    return np.atleast_2d(np.asarray(z, dtype=np.float64))


def run(args) -> int:
    """Run ``roa query``; returns the exit status 0."""
    from surrogate import StabilitySurrogate, read_model_file
    from surrogate.verify import as_margin

    from ..systems import load_with_labeller, system_for_model

    mp = Path(args.model)
    if not mp.exists():
        raise CLIError(f"model file {args.model!r} does not exist")
    if args.margin is not None and not args.verify:
        raise CLIError("--margin needs --verify")
    if args.margin is not None:
        try:
            as_margin(args.margin)
        except ValueError:
            raise CLIError(f"--margin takes one or two numbers >= 0 (below and above the threshold), "
                           f"got {' '.join(map(str, args.margin))}") from None
    try:
        file = read_model_file(mp)  # read once: its metadata say which system it needs
    except ValueError:
        from surrogate.basin_file import is_basin_file

        if is_basin_file(mp):
            raise CLIError(f"model {args.model!r} is a basin surrogate (several attractors): answer with "
                           f"roa basins PROBLEM.py --model {args.model} --from {args.points}") from None
        raise
    if args.verify:
        model = load_with_labeller(file, args.case)
        if args.margin is None and model.verify_margin_ is None:
            raise CLIError(f"model {args.model!r} records no verification margin (trained before it was chosen); "
                           "pass --margin")
    else:
        lookahead = (file.metadata.get("params") or {}).get("lookahead")
        system = None
        if lookahead is not None:  # it reads states a flow ahead: its system answers too
            system = system_for_model(file.metadata, args.case)
            if system is None:
                raise CLIError(f"model {args.model!r} reads the state after {float(lookahead):g} s of its system's "
                               "flow but records no plant case; pass --case")
        model = StabilitySurrogate.load(file, system=system)
    z = read_points(Path(args.points), model.names_)
    if z.shape[1] != len(model.names_):
        raise CLIError(f"points file {args.points!r} has {z.shape[1]} columns (shape {z.shape}); the model's points "
                       f"have {len(model.names_)} ({','.join(map(str, model.names_))})")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        got = model.answer(z, out_of_domain=args.out_of_domain, verify=bool(args.verify), margin=args.margin)
    for w in caught:
        print(f"roa: warning: {w.message}", file=sys.stderr)
    cols = [z, got.p_stable, got.uncertainty, got.stable.astype(float), got.stage.astype(float)]
    header = list(model.names_) + ["p_stable", "uncertainty", "stable", "stage"]
    if args.verify:
        cols.append(got.verified.astype(float))
        header.append("verified")
        print(f"verified {int(got.verified.sum())} of {len(z)} points with the solver", file=sys.stderr)
    table = np.column_stack(cols)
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


def add_parser(subparsers):
    """Register ``query`` on the ``roa`` sub-command set."""
    q = subparsers.add_parser("query", help="P(stable) and uncertainty of points from a trained model")
    q.add_argument("model", help="model file written by roa train")
    q.add_argument("points", help="points, one per row in analysis coordinates (.csv or .npy)")
    q.add_argument("--out", default=None, help="write the results (.csv or .npy) instead of printing")
    q.add_argument("--out-of-domain", choices=("warn", "raise", "ignore"), default="warn")
    q.add_argument("--verify", action="store_true",
                   help="label the points where the ensemble is unsure with the solver (adds a 'verified' column)")
    q.add_argument("--margin", type=float, nargs="+", default=None, metavar="M",
                   help="for --verify: the unsure interval's width below and above the threshold, "
                        "one number for both or two (default: the model's)")
    q.add_argument("--case", default=None, help="for --verify: 'seed' or a case TOML (default: the model's)")
    q.set_defaults(func=run)
    return q
