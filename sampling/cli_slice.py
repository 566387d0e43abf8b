"""``roa slice``: islands and holes of a saved surrogate's stable set on a hyperplane.

    roa slice MODEL --normal 1,1,1,1 --intercept 30 [--resolution N] [--no-verify]
              [--case seed|CASE.toml] [--n-verify K] [--connectivity face|full]
              [--json REPORT.json] --out FIG.png

Prints the component table (:meth:`surrogate.islands.SliceReport.table`) and writes the
cross-section figure (:func:`surrogate.plots.plot_slice`, paper Fig. 7).  Components are checked
with the solver unless ``--no-verify``; the system for that is rebuilt from ``--case`` or, by
default, from the plant case recorded in the model's metadata, and must have the fingerprint the
model was trained for (steady or post-fault plant of the case).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["add_parser", "cmd_slice", "system_for_model"]


def _error(message: str) -> Exception:
    from sampling.cli import CLIError

    return CLIError(message)


def _normal(text: str) -> list[float]:
    try:
        values = [float(v) for v in str(text).replace(" ", "").split(",") if v != ""]
    except ValueError:
        raise _error(f"--normal must be comma-separated numbers like 1,1,1,1, got {text!r}") from None
    if not values:
        raise _error("--normal must not be empty")
    return values


def _candidates(case) -> list:
    """The systems a model of ``case`` can have been trained for: steady, then post-fault."""
    from solvers.plant import PlantSystem, post_fault_system

    systems = [PlantSystem(case)]
    if getattr(case, "fault", None) is not None:
        systems.append(post_fault_system(case))
    return systems


def _match(case, saved_fp: str | None, source: str):
    systems = _candidates(case)
    if saved_fp is None:
        return systems[0]
    for s in systems:
        if s.fingerprint == saved_fp:
            return s
    got = ", ".join(s.fingerprint for s in systems)
    raise _error(
        f"the model was trained for system fingerprint {saved_fp}, but case {source} gives {got} "
        f"(steady{', post-fault' if len(systems) > 1 else ''}); pass the right --case"
    )


def system_for_model(metadata: dict, case: str | None = None):
    """The plant system a saved model belongs to, or None when it records no plant case.

    Parameters
    ----------
    metadata : dict
        The model's ``metadata_`` (``metadata["system"] = {"fingerprint", "describe"}``).
    case : str, optional
        ``"seed"`` or a case TOML path; default the case recorded in ``metadata`` (a
        ``PlantSystem``'s ``describe()["case"]``).

    Raises
    ------
    CLIError
        If the case cannot be read or gives a system of another fingerprint.
    """
    from sampling.cli import resolve_case
    from solvers.cases import CaseError, PlantCase, seed_case

    recorded = (metadata or {}).get("system") or {}
    saved_fp = recorded.get("fingerprint")
    if case is not None:
        return _match(resolve_case(case), saved_fp, repr(case))
    desc = recorded.get("describe") or {}
    if desc.get("kind") != "PlantSystem" or "case" not in desc:
        return None
    try:
        rebuilt = PlantCase.from_dict(desc["case"], source="the model's recorded case")
    except CaseError as exc:
        raise _error(f"the model's recorded case is invalid ({exc}); pass --case") from None
    from sampling.cli import CLIError

    try:
        return _match(rebuilt, saved_fp, "recorded in the model")
    except CLIError:
        if desc["case"].get("name") == "seed":
            return _match(seed_case(), saved_fp, "'seed'")
        raise


def _out_path(text: str) -> Path:
    import matplotlib.figure

    out = Path(text)
    if out.is_dir():
        raise _error(f"--out {text!r} is a directory; give a figure file such as slice.png")
    ext = out.suffix.lower().lstrip(".")
    supported = matplotlib.figure.Figure().canvas.get_supported_filetypes()
    if ext not in supported:
        raise _error(f"--out {text!r}: unknown figure type {ext or '(none)'!r}; use one of {', '.join(sorted(supported))}")
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    return out


def cmd_slice(args) -> int:
    """Run ``roa slice`` (see the module docstring); returns the exit status 0.

    Raises
    ------
    CLIError, ValueError, OSError
        For bad input: the ``roa`` entry point reports them in one line with exit status 2.
    """
    from sampling.cli import CLIError
    from surrogate import StabilitySurrogate, find_islands
    from surrogate.islands import CONNECTIVITIES
    from surrogate.plots import plot_slice

    import matplotlib.pyplot as plt

    normal = _normal(args.normal)
    if args.resolution is not None and args.resolution < 2:
        raise _error(f"--resolution must be at least 2, got {args.resolution}")
    if args.n_verify < 1:
        raise _error(f"--n-verify must be positive, got {args.n_verify}")
    if args.connectivity not in CONNECTIVITIES:
        raise _error(f"--connectivity must be one of {CONNECTIVITIES}")
    path = Path(args.model)
    if not path.is_file():
        raise _error(f"model {args.model!r}: no such file")
    out = _out_path(args.out)
    model = StabilitySurrogate.load(path)
    if len(normal) != model.n_features_in_:
        raise _error(
            f"--normal has {len(normal)} entries but the model has {model.n_features_in_} coordinates "
            f"({', '.join(model.names_)})"
        )
    verify = not args.no_verify
    system = None
    try:
        system = system_for_model(model.metadata_, args.case)
    except (CLIError, ValueError, OSError):  # without a check, go on without a system
        if verify or args.case is not None:
            raise
    if system is None and verify:
        desc = ((model.metadata_.get("system") or {}).get("describe") or {})
        what = f"{desc.get('kind', 'no system')} {desc.get('name', '')!r}".strip() if desc else "no system"
        raise _error(
            f"cannot verify: the model records no plant case (it was trained for {what}); "
            "pass --case seed|CASE.toml or --no-verify"
        )
    if system is not None:
        model = StabilitySurrogate.load(path, system=system)
    report = find_islands(
        model, normal, args.intercept, resolution=args.resolution, verify=verify, system=system,
        connectivity=args.connectivity, n_verify=args.n_verify,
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
    p.set_defaults(func=cmd_slice)
    return p
