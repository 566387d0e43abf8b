"""``roa slice``: islands and holes of a saved surrogate's stable set on a hyperplane.

    roa slice MODEL --normal 1,1,1,1 --intercept 30 [--resolution N] [--no-verify]
              [--case seed|CASE.toml] [--n-verify K] [--connectivity face|full]
              [--json REPORT.json] --out FIG.png

Prints the component table (:meth:`surrogate.SliceReport.table`) and writes the
cross-section figure (:func:`surrogate.plots.plot_slice`, paper Fig. 7).  Components are checked
with the solver unless ``--no-verify``; the system for that is rebuilt from ``--case`` or, by
default, from the plant case recorded in the model's metadata, and must have the fingerprint the
model was trained for (steady or post-fault plant of the case): :func:`sampling.systems.system_for_model`,
labelled as the model records (:func:`sampling.systems.labeller_for_model`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .common import CLIError

__all__ = ["add_parser", "run"]


def _normal(text: str) -> list[float]:
    try:
        values = [float(v) for v in str(text).replace(" ", "").split(",") if v != ""]
    except ValueError:
        raise CLIError(f"--normal must be comma-separated numbers like 1,1,1,1, got {text!r}") from None
    if not values:
        raise CLIError("--normal must not be empty")
    return values


def _out_path(text: str) -> Path:
    import matplotlib.figure

    out = Path(text)
    if out.is_dir():
        raise CLIError(f"--out {text!r} is a directory; give a figure file such as slice.png")
    ext = out.suffix.lower().lstrip(".")
    supported = matplotlib.figure.Figure().canvas.get_supported_filetypes()
    if ext not in supported:
        raise CLIError(f"--out {text!r}: unknown figure type {ext or '(none)'!r}; use one of {', '.join(sorted(supported))}")
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    return out


def run(args) -> int:
    """Run ``roa slice`` (see the module docstring); returns the exit status 0.

    Raises
    ------
    CLIError, ValueError (CaseError among them), OSError
        For bad input: the ``roa`` entry point reports them in one line with exit status 2.
    """
    from surrogate import StabilitySurrogate, find_islands, read_model_file
    from surrogate.islands import CONNECTIVITIES
    from surrogate.plots import plot_slice

    from ..systems import labeller_for_model, system_for_model

    import matplotlib.pyplot as plt

    normal = _normal(args.normal)
    if args.resolution is not None and args.resolution < 2:
        raise CLIError(f"--resolution must be at least 2, got {args.resolution}")
    if args.n_verify < 1:
        raise CLIError(f"--n-verify must be positive, got {args.n_verify}")
    if args.connectivity not in CONNECTIVITIES:
        raise CLIError(f"--connectivity must be one of {CONNECTIVITIES}")
    path = Path(args.model)
    if not path.is_file():
        raise CLIError(f"model {args.model!r}: no such file")
    out = _out_path(args.out)
    file = read_model_file(path)  # read once: its metadata say which system to build
    model = StabilitySurrogate.load(file)
    if len(normal) != model.n_features_in_:
        raise CLIError(
            f"--normal has {len(normal)} entries but the model has {model.n_features_in_} coordinates "
            f"({', '.join(model.names_)})"
        )
    verify = not args.no_verify
    system = None
    try:
        system = system_for_model(model.metadata_, args.case)
    except (ValueError, OSError):  # a CaseError too; without a check, go on without a system
        if verify or args.case is not None:
            raise
    if system is None and verify:
        desc = ((model.metadata_.get("system") or {}).get("describe") or {})
        what = f"{desc.get('kind', 'no system')} {desc.get('name', '')!r}".strip() if desc else "no system"
        raise CLIError(
            f"cannot verify: the model records no plant case (it was trained for {what}); "
            "pass --case seed|CASE.toml or --no-verify"
        )
    if system is not None:
        model = StabilitySurrogate.load(file, system=system)
    label_fn = labeller_for_model(model, system) if verify else None
    report = find_islands(
        model, normal, args.intercept, resolution=args.resolution, verify=verify, label_fn=label_fn,
        connectivity=args.connectivity, n_verify=args.n_verify,
        equilibrium=None if system is None else system.z0,
    )
    print(report.table())
    fig = plot_slice(report)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    written = [str(out)]
    if args.json:
        jpath = Path(args.json)
        jpath.write_text(json.dumps(report.to_dict(), indent=2))
        written.append(str(jpath))
    print(f"wrote {', '.join(written)}")
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``slice`` on the ``roa`` sub-command set (``parser.add_subparsers(...)``)."""
    p = subparsers.add_parser(
        "slice", help="islands and holes of a saved surrogate on a hyperplane, checked with the solver",
        description="Cut a saved surrogate's stable set with the hyperplane normal . z = intercept, "
        "list its connected components (islands, holes), check them with the solver and draw the "
        "cross-section.",
    )
    p.add_argument("model", help="saved surrogate file (StabilitySurrogate.save)")
    p.add_argument("--normal", required=True, help="normal vector, comma-separated, e.g. 1,1,1,1")
    p.add_argument("--intercept", type=float, required=True, help="right-hand side of normal . z = intercept")
    p.add_argument("--resolution", type=int, default=None, help="grid nodes per plane axis (default by dimension)")
    p.add_argument("--no-verify", action="store_true", help="do not check the components with the solver")
    p.add_argument("--case", default=None, help="'seed' or a case TOML for the check (default: the model's case)")
    p.add_argument("--n-verify", type=int, default=5, help="solver labels per component")
    p.add_argument("--connectivity", default="face", help="face or full neighbourhood of stable nodes")
    p.add_argument("--json", default=None, help="also write the report as JSON to this file")
    p.add_argument("--out", required=True, help="figure file (.png, .pdf, ...)")
    p.set_defaults(func=run)
    return p
