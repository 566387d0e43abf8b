"""The ``roa`` command.

    roa tlroa --case seed|CASE.toml [--n-initial N] [--horizon T] --out DIR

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

__all__ = ["main", "resolve_case"]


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
    return p


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            raise CLIError("a command is required (tlroa); see roa --help")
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
