"""What ``roa network CASE [--scan scan.csv] --out DIR`` does, as a library function.

:func:`network_report` reduces a case's network (a description, or port matrices checked
against a measured scan), writes the scan, the fit, its picture and the reduced case to a
directory, and returns a :class:`NetworkReport` whose :meth:`~NetworkReport.summary` is the
text to print.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..plant.case import CaseError, PlantCase, save_case
from .description import is_description, parse_description
from .reduction import ReducedNetwork, _options, case_dict_from_description, read_case_dict, reduce_network
from .scan import FIT_RTOL, HALF_BAND, NonlinearBandWarning, Scan, ScanFit, fit_scan, read_scan_csv, write_scan_csv
from .scan_plot import plot_scan

__all__ = ["NetworkReport", "network_report"]


@dataclass
class NetworkReport:
    """The outcome of :func:`network_report`.

    Attributes
    ----------
    case : PlantCase
        The reduced case (port matrices), as :func:`solvers.load_case` would build it.
    scan : Scan
        Scan of the case's ports [Ohm] (after machine equivalents).
    fit : ScanFit
        Paper eq. 8: ``R`` [Ohm], ``L`` [H], residuals.
    source : str
        ``"description"`` (scan computed by nodal analysis), ``"description+scan"`` (a
        description with a measured scan) or ``"matrices+scan"`` (port matrices checked
        against a measured scan).
    groups : tuple of tuple of str
        Description ports merged into each case port (one each for port matrices).
    warnings : list of str
        Fit warnings (:class:`solvers.network.scan.NonlinearBandWarning`), also re-issued.
    typed : dict, optional
        For ``"matrices+scan"``: the case's own ``R`` and ``L`` and their largest relative
        difference from the fit.
    files : dict
        What was written: ``scan_csv``, ``fit_json``, ``figure``, ``case_toml``.
    """

    case: PlantCase
    scan: Scan
    fit: ScanFit
    source: str
    groups: tuple
    warnings: list = field(default_factory=list)
    typed: dict | None = None
    files: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        E = self.case.network.E
        return {
            "case": self.case.name, "source": self.source, "frequency_Hz": self.case.frequency,
            "state_dimension": 2 * self.case.n, "groups": [list(g) for g in self.groups],
            "fit": self.fit.to_dict(), "E_d_V": E.real.tolist(), "E_q_V": E.imag.tolist(),
            "warnings": list(self.warnings), "typed": self.typed, "files": {k: str(v) for k, v in self.files.items()},
        }

    def summary(self) -> str:
        """The printable report: ports, fitted r_ij [mOhm] and L_ij [uH], residuals, E, warnings, files."""
        fit, n = self.fit, self.case.n
        lines = [f"case {self.case.name}: {n} ports, state dimension {2 * n}; scan {self.source}, "
                 f"{len(self.scan.f)} frequencies {self.scan.f[0]:g} .. {self.scan.f[-1]:g} Hz; "
                 f"fit over {fit.fc:g} +- {fit.half_band:g} Hz ({fit.n_band} points, paper eq. 8)"]
        for k, (c, g) in enumerate(zip(self.case.converters, self.groups)):
            merged = f"  (equivalent of {', '.join(g)})" if len(g) > 1 else ""
            lines.append(f"  port {k + 1}: {c.name}{merged}")
        w = max(12, max(len(f"Z{i + 1}{j + 1}") for i in range(n) for j in range(n)) + 2)
        lines.append(f"  {'entry':<{w}}{'r [mOhm]':>14}{'L [uH]':>14}{'residual [%]':>14}")
        for i in range(n):
            for j in range(i, n):
                flag = "  <- not near-linear" if (i, j) in fit.nonlinear else ""
                lines.append(f"  {f'Z{i + 1}{j + 1}':<{w}}{1e3 * fit.R[i, j]:14.6g}{1e6 * fit.L[i, j]:14.6g}"
                             f"{100 * fit.relative_residual[i, j]:14.3g}{flag}")
        E = self.case.network.E
        lines.append("  open-circuit voltages E [V peak]: " + ", ".join(
            f"{e.real:.6g}{e.imag:+.3g}j" for e in E))
        if self.typed is not None:
            lines.append(f"  the case's own R, L differ from the fit by up to {100 * self.typed['max_relative_difference']:.3g} %")
        for msg in self.warnings:
            lines.append(f"  warning: {msg}")
        if self.files:
            lines.append("wrote " + ", ".join(str(v) for v in self.files.values()))
        return "\n".join(lines)


def network_report(case, out, scan=None, *, equivalents=None, half_band: float | None = None,
                   rtol: float | None = None) -> NetworkReport:
    """Scan, fit and residuals of a case's network, written to ``out`` (``roa network``).

    Parameters
    ----------
    case : path
        Case TOML file: a network description (the scan is computed by nodal analysis, or
        taken from ``scan``), or port matrices (then ``scan`` is required and the case's
        ``R``, ``L`` are compared with its fit).
    out : path
        Output directory (created).  Written: ``scan.csv`` (the scan of the description's
        ports, :func:`solvers.network.scan.write_scan_csv`), ``fit.json`` (:meth:`NetworkReport.to_dict`),
        ``scan.png`` (:func:`solvers.network.scan_plot.plot_scan`) and ``case.toml`` (the reduced case
        in port-matrix form, for ``roa train --case``).
    scan : path, optional
        A measured scan as CSV (:func:`solvers.network.scan.read_scan_csv`): of the description's ports
        (strings, then converters; merged into equivalents like a computed scan), or, for port
        matrices, of the case's ports.
    equivalents : optional
        Overrides the file's ``[network] equivalents`` (:func:`solvers.network.equivalents.group_ports`).
    half_band : float, optional
        Fit band half-width [Hz] (default the file's ``fit_half_band`` or 5 Hz).
    rtol : float, optional
        Relative residual limit of a near-linear band [-] (default the file's ``fit_rtol`` or
        :data:`solvers.network.scan.FIT_RTOL`).

    Returns
    -------
    NetworkReport

    Raises
    ------
    CaseError
        One line, for a bad case or scan file, a port-matrix case without ``scan``, or an
        ``out`` that is a file.
    """
    p = Path(case)
    d = read_case_dict(p)
    outd = Path(out)
    if outd.exists() and not outd.is_dir():
        raise CaseError(f"output {str(outd)!r} exists and is not a directory")
    caught: list[str] = []
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always", NonlinearBandWarning)
        if is_description(d.get("network")):
            rep, full = _from_description(d, p.name, scan, equivalents, half_band, rtol)
        else:
            if scan is None:
                raise CaseError(f"{p.name} gives port matrices, not a network description: there is nothing to "
                                "scan; give a measured scan (--scan scan.csv)")
            rep, full = _from_matrices(d, p.name, scan, half_band, rtol)
        caught = [str(w.message) for w in rec if issubclass(w.category, NonlinearBandWarning)]
        others = [w for w in rec if not issubclass(w.category, NonlinearBandWarning)]
    for w in others:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    for msg in dict.fromkeys(caught):
        warnings.warn(msg, NonlinearBandWarning, stacklevel=2)
    rep.warnings = list(dict.fromkeys(caught))
    outd.mkdir(parents=True, exist_ok=True)
    files = {"scan_csv": outd / "scan.csv", "fit_json": outd / "fit.json", "figure": outd / "scan.png",
             "case_toml": outd / "case.toml"}
    write_scan_csv(full, files["scan_csv"])
    plot_scan(rep.scan, rep.fit, files["figure"], title=f"{rep.case.name}: multi-port impedance scan, grid shorted")
    save_case(rep.case, files["case_toml"])
    rep.files = files
    files["fit_json"].write_text(json.dumps(rep.to_dict(), indent=2))
    return rep


def _from_description(d, name, scan_path, equivalents, half_band, rtol):
    desc = parse_description(d, name)
    net = d["network"]
    eq, hb, rt = _options(net, name)
    eq = eq if equivalents is None else equivalents
    hb = hb if half_band is None else float(half_band)
    rt = rt if rtol is None else float(rtol)
    measured = None
    if scan_path is not None:
        measured = read_scan_csv(scan_path, ports=None)
        measured = Scan(measured.f, measured.Z, desc.port_names) if measured.n == desc.n_ports else measured
    red: ReducedNetwork = reduce_network(desc, eq, measured, half_band=hb, rtol=rt, where=name)
    dd = {**d, "network": {**net, "fit_half_band": hb, "fit_rtol": rt}}
    cd = case_dict_from_description(dd, name, equivalents=eq, scan=measured, warn=False)
    case = PlantCase.from_dict(cd, source=name)
    src = "description+scan" if measured is not None else "description"
    return NetworkReport(case, red.scan, red.fit, src, red.groups), red.full_scan


def _from_matrices(d, name, scan_path, half_band, rtol):
    case = PlantCase.from_dict(d, source=name)
    names = tuple(c.name for c in case.converters)
    s = read_scan_csv(scan_path)
    if s.n != case.n:
        raise CaseError(f"{Path(scan_path).name} has {s.n} ports, case {name} has {case.n} ({', '.join(names)})")
    s = Scan(s.f, s.Z, names)
    fit = fit_scan(s, case.frequency, HALF_BAND if half_band is None else half_band,
                   FIT_RTOL if rtol is None else rtol, where=Path(scan_path).name)
    scale = np.sqrt(np.outer(np.diag(case.network.R), np.diag(case.network.R)))
    lscale = np.sqrt(np.outer(np.diag(case.network.L), np.diag(case.network.L)))
    diff = max(float(np.max(np.abs(fit.R - case.network.R) / np.where(scale > 0, scale, np.inf))),
               float(np.max(np.abs(fit.L - case.network.L) / lscale)))
    typed = {"R": case.network.R.tolist(), "L": case.network.L.tolist(), "max_relative_difference": diff}
    net = type(case.network).build(fit.R, fit.L, case.network.E.real, case.network.E.imag, case.n)
    fitted = case.with_(network=net)
    return NetworkReport(fitted, s, fit, "matrices+scan", tuple((c,) for c in names), typed=typed), s
