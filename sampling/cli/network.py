"""``roa network``: the multi-port frequency scan of a case's network, its fit and residuals.

    roa network CASE.toml [--scan SCAN.csv] [--equivalents each|one|K] --out DIR
"""

from __future__ import annotations

from .common import CLIError

__all__ = ["add_parser", "run"]


def _equivalents(text: str | None):
    """``--equivalents``: ``each``, ``one`` or a positive number of equivalents."""
    if text is None or text in ("each", "one"):
        return text
    try:
        k = int(text)
    except ValueError:
        raise CLIError(f"--equivalents must be 'each', 'one' or a positive integer, got {text!r}") from None
    if k < 1:
        raise CLIError(f"--equivalents must be 'each', 'one' or a positive integer, got {text!r}")
    return k


def run(args) -> int:
    """Run ``roa network``; returns the exit status 0."""
    from solvers.network.report import network_report

    report = network_report(args.case, args.out, args.scan, equivalents=_equivalents(args.equivalents),
                            half_band=args.half_band)
    print(report.summary())
    return 0


def add_parser(subparsers):
    """Register ``network`` on the ``roa`` sub-command set."""
    p = subparsers.add_parser("network", help="frequency scan of a case's network, the eq. 8 fit and its residuals")
    p.add_argument("case", help="case TOML file (a network description, or port matrices with --scan)")
    p.add_argument("--scan", default=None, help="measured scan CSV (f_Hz, Z11_re, Z11_im, Z12_re, ...)")
    p.add_argument("--equivalents", default=None,
                   help="machine equivalents: 'each' string its own, 'one' aggregate, or their number K")
    p.add_argument("--half-band", type=float, default=None, help="fit band half-width [Hz] (default 5)")
    p.add_argument("--out", required=True, help="output directory")
    p.set_defaults(func=run)
    return p
