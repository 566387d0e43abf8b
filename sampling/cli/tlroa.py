"""``roa tlroa``: reverse-time TLRoA of a case: summary, figures, points.

    roa tlroa --case seed|CASE.toml [--system pre-fault|post-fault] [--n-initial N] [--horizon T]
              [--executor SPEC] --out DIR

``--system post-fault``: the TLRoA at the clearing instant of the time-varying post-fault plant
(:func:`sampling.systems.system_for_case`), its inputs integrated backwards from t = T to t = 0
(:func:`solvers.reverse_time_tlroa`).
"""

from __future__ import annotations

import json
import time

import numpy as np
import torch

from ..defaults import SYSTEMS
from .common import add_executor_option, executor_spec, output_dir, positive_int, seed
from .common import horizon as check_horizon

__all__ = ["add_parser", "run"]


def run(args) -> int:
    """Run ``roa tlroa``; returns the exit status 0."""
    from solvers import resolve_case, reverse_time_tlroa

    from ..executors import open_executor
    from ..systems import system_for_case
    from ..plots import plot_ellipsoid_projections, plot_tlroa

    case = resolve_case(args.case)
    horizon = case.horizon if args.horizon is None else args.horizon
    positive_int("--n-initial", args.n_initial)
    positive_int("--samples", args.samples)
    seed(args.seed)
    check_horizon(args.horizon)
    out = output_dir(args.out)
    t0 = time.perf_counter()
    system, ell = system_for_case(case, args.system)
    with open_executor(executor_spec(args)) as ex:
        res = reverse_time_tlroa(system, horizon, args.n_initial, ellipsoid=ell, n_samples=args.samples,
                                 seed=args.seed, executor=ex)
    elapsed = time.perf_counter() - t0
    in_dom = system.in_domain(torch.as_tensor(res.interior)).numpy()
    summary = {
        "case": case.name,
        "system": args.system,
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


def add_parser(subparsers):
    """Register ``tlroa`` on the ``roa`` sub-command set."""
    t = subparsers.add_parser("tlroa", help="reverse-time TLRoA of a case: summary, figures, points")
    t.add_argument("--case", default="seed", help="'seed' or a case TOML file")
    t.add_argument("--system", choices=SYSTEMS, default="pre-fault",
                   help="the steady plant or the (time-varying) post-fault plant of the case's [fault]")
    t.add_argument("--n-initial", type=int, default=2000, help="surface points of the initial region")
    t.add_argument("--samples", type=int, default=20, help="interior samples per trajectory")
    t.add_argument("--horizon", type=float, default=None, help="T [s] (default: the case's)")
    t.add_argument("--seed", type=int, default=0)
    add_executor_option(t)
    t.add_argument("--out", required=True, help="output directory")
    t.set_defaults(func=run)
    return t
