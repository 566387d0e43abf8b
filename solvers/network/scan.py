"""Multi-port impedance scans: the fit of paper eq. 8, and scans read from and written to CSV.

A scan is ``Z_ij(f)`` seen from the converter ports (computed by
:func:`solvers.network.description.port_scan` or exported by an EMT/RMS tool).  The fit (paper eq. 8)::

    r_ij = Re Z_ij(fc)          L_ij = m_ij / (2 pi),   m_ij the slope of Im Z_ij over fc +- 5 Hz

holds where the scan is near-linear over the band: a pure R-L network has ``Re Z = R`` and
``Im Z = 2 pi f L`` at every frequency, so the fit recovers R and L exactly; shunt capacitance
bends ``Im Z`` and a resonance near the fundamental breaks the fit.  The residual
``max |Z_ij(f) - (r_ij + j 2 pi f L_ij)|`` over the band, relative to ``sqrt(|Z_ii(fc)| |Z_jj(fc)|)``,
measures it, and :class:`NonlinearBandWarning` is raised where it exceeds ``rtol``.

CSV layout (the usual export): one row per frequency; a header line; the first column is the
frequency [Hz] (named e.g. ``f_Hz``), then the real and imaginary part [Ohm] of each entry,
named ``Z<i><j>_re`` and ``Z<i><j>_im`` with 1-based port indices (``Z<i>_<j>_re`` for any
number of ports, as written when there are more than 9).  Either every entry or only ``i <= j``
may be given (a passive network's scan is symmetric; where both ``Z_ij`` and ``Z_ji`` are given
they must agree).  Lines starting with ``#`` are comments.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..plant.parts import CaseError
from ..ode.checks import read_text

__all__ = ["Scan", "ScanFit", "NonlinearBandWarning", "fit_scan", "read_scan_csv", "write_scan_csv",
           "HALF_BAND", "FIT_RTOL"]

#: Half-width of the fit band around the fundamental [Hz] (paper eq. 8).
HALF_BAND = 5.0
#: Relative residual over the band above which the fit is reported as not near-linear [-].
FIT_RTOL = 0.02
#: Relative asymmetry of a scan accepted as rounding [-].
SYMMETRY_RTOL = 1e-6


class NonlinearBandWarning(UserWarning):
    """The scan is not near-linear over the fit band (a resonance near the fundamental)."""


@dataclass(frozen=True)
class Scan:
    """A multi-port impedance scan.

    Attributes
    ----------
    f : ndarray, shape (m,)
        Frequencies [Hz], strictly increasing.
    Z : ndarray, shape (m, n, n), complex
        Port impedance matrix at each frequency [Ohm].
    ports : tuple of str
        Port names, in matrix order.
    """

    f: np.ndarray
    Z: np.ndarray
    ports: tuple

    def __post_init__(self) -> None:
        f, Z = np.asarray(self.f), np.asarray(self.Z)
        if f.ndim != 1 or not np.issubdtype(f.dtype, np.number) or np.iscomplexobj(f) or not np.all(np.isfinite(f)):
            raise CaseError(f"Scan: f must be a 1-D array of finite real frequencies [Hz], got shape {f.shape}")
        if Z.ndim != 3 or Z.shape[0] != len(f) or Z.shape[1] != Z.shape[2]:
            raise CaseError(f"Scan: Z must have shape (len(f), n, n) = ({len(f)}, n, n), got {Z.shape}")
        if not np.all(np.isfinite(Z)):
            raise CaseError("Scan: Z must be finite")
        if len(tuple(self.ports)) != Z.shape[1]:
            raise CaseError(f"Scan: {len(tuple(self.ports))} port name(s) for a {Z.shape[1]}-port Z")
        bad = np.flatnonzero(np.diff(f) <= 0)
        if len(bad):
            k = int(bad[0])
            raise CaseError(f"Scan: frequencies must increase strictly: f[{k + 1}] = {f[k + 1]:g} Hz follows "
                            f"f[{k}] = {f[k]:g} Hz (sort the scan by frequency)")

    @property
    def n(self) -> int:
        return self.Z.shape[1]

    def congruence(self, T: np.ndarray, ports) -> "Scan":
        """``T^T Z(f) T``: the scan of merged ports (machine equivalents, :mod:`solvers.network.equivalents`)."""
        T = np.asarray(T, dtype=np.float64)
        return Scan(self.f, np.einsum("ia,mij,jb->mab", T, self.Z, T), tuple(ports))


@dataclass(frozen=True)
class ScanFit:
    """The fitted port model of paper eq. 8 and how well it matches the scan.

    Attributes
    ----------
    R : ndarray, shape (n, n)
        ``r_ij = Re Z_ij(fc)`` [Ohm].
    L : ndarray, shape (n, n)
        ``L_ij`` = slope of ``Im Z_ij`` over the band / (2 pi) [H].
    fc : float
        Centre of the band [Hz].
    half_band : float
        Half-width of the band [Hz].
    residual : ndarray, shape (n, n)
        ``max_f |Z_ij(f) - (r_ij + j 2 pi f L_ij)|`` over the band [Ohm].
    relative_residual : ndarray, shape (n, n)
        ``residual`` over ``sqrt(|Z_ii(fc)| |Z_jj(fc)|)`` [-].
    rtol : float
        Threshold of ``relative_residual`` for a near-linear band [-].
    n_band : int
        Scan points in the band.
    ports : tuple of str
    """

    R: np.ndarray
    L: np.ndarray
    fc: float
    half_band: float
    residual: np.ndarray
    relative_residual: np.ndarray
    rtol: float
    n_band: int
    ports: tuple

    @property
    def nonlinear(self) -> list[tuple[int, int]]:
        """Entries ``(i, j)`` (0-based, ``i <= j``) whose band is not near-linear."""
        n = self.R.shape[0]
        return [(i, j) for i in range(n) for j in range(i, n) if self.relative_residual[i, j] > self.rtol]

    def model(self, f) -> np.ndarray:
        """``R + j 2 pi f L`` at frequencies ``f`` [Hz] -> shape (m, n, n) [Ohm]."""
        f = np.atleast_1d(np.asarray(f, dtype=np.float64))
        return self.R[None] + 2j * np.pi * f[:, None, None] * self.L[None]

    def to_dict(self) -> dict:
        return {
            "ports": list(self.ports), "fc_Hz": self.fc, "half_band_Hz": self.half_band, "n_band": self.n_band,
            "R_ohm": self.R.tolist(), "L_H": self.L.tolist(), "residual_ohm": self.residual.tolist(),
            "relative_residual": self.relative_residual.tolist(), "rtol": self.rtol,
            "nonlinear": [f"Z{i + 1}{j + 1}" for i, j in self.nonlinear],
        }


def _check_symmetric(Z: np.ndarray, f: np.ndarray, where: str) -> None:
    scale = np.sqrt(np.abs(np.einsum("mii->mi", Z))[:, :, None] * np.abs(np.einsum("mii->mi", Z))[:, None, :])
    gap = np.abs(Z - np.swapaxes(Z, 1, 2))
    bad = gap > SYMMETRY_RTOL * np.maximum(scale, 1e-300)
    if bad.any():
        m, i, j = (int(v) for v in np.argwhere(bad)[0])
        i, j = min(i, j), max(i, j)
        raise CaseError(f"{where}: Z{i + 1}{j + 1} = {Z[m, i, j]:.6g} but Z{j + 1}{i + 1} = {Z[m, j, i]:.6g} "
                        f"at f = {f[m]:g} Hz: a passive network's scan is symmetric")


def fit_scan(scan: Scan, fc: float = 50.0, half_band: float = HALF_BAND, rtol: float = FIT_RTOL, *,
             warn: bool = True, where: str = "scan") -> ScanFit:
    """Fit ``r_ij``, ``L_ij`` to a scan around ``fc`` (paper eq. 8).

    Parameters
    ----------
    scan : Scan
    fc : float
        Band centre, the fundamental [Hz].
    half_band : float
        Band half-width [Hz] (paper: 5 Hz, the PLL frequency limit).
    rtol : float
        Relative residual above which the band is reported as not near-linear [-].
    warn : bool
        Raise :class:`NonlinearBandWarning` for such entries.
    where : str
        Name of the scan in messages.

    Returns
    -------
    ScanFit

    Raises
    ------
    CaseError
        If the scan does not cover ``fc +- half_band``, has fewer than 3 points in the band, or
        is not symmetric.
    """
    f, Z = np.asarray(scan.f, dtype=np.float64), np.asarray(scan.Z, dtype=complex)
    lo, hi = fc - half_band, fc + half_band
    tol = 1e-9 * max(1.0, fc)
    if f[0] > lo + tol or f[-1] < hi - tol:
        raise CaseError(f"{where} covers {f[0]:g} .. {f[-1]:g} Hz, not the fit band {lo:g} .. {hi:g} Hz")
    band = (f >= lo - tol) & (f <= hi + tol)
    if band.sum() < 3:
        raise CaseError(f"{where} has {int(band.sum())} point(s) in the fit band {lo:g} .. {hi:g} Hz; at least 3 needed")
    _check_symmetric(Z, f, where)
    Z = 0.5 * (Z + np.swapaxes(Z, 1, 2))
    fb, Zb = f[band], Z[band]
    n = Z.shape[1]
    R = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            R[i, j] = np.interp(fc, f, Z[:, i, j].real)
    # least-squares slope of Im Z over the band, centred for conditioning
    x = fb - fb.mean()
    m = np.einsum("k,kij->ij", x, Zb.imag) / np.dot(x, x)
    L = m / (2 * np.pi)
    R, L = 0.5 * (R + R.T), 0.5 * (L + L.T)
    fit_b = R[None] + 2j * np.pi * fb[:, None, None] * L[None]
    res = np.abs(Zb - fit_b).max(axis=0)
    d = np.array([abs(complex(np.interp(fc, f, Z[:, i, i].real), np.interp(fc, f, Z[:, i, i].imag))) for i in range(n)])
    scale = np.sqrt(np.outer(d, d))
    rel = res / np.where(scale > 0, scale, np.inf)
    out = ScanFit(R, L, float(fc), float(half_band), res, rel, float(rtol), int(band.sum()), tuple(scan.ports))
    if warn and out.nonlinear:
        worst = max(out.nonlinear, key=lambda ij: rel[ij])
        names = ", ".join(f"Z{i + 1}{j + 1}" for i, j in out.nonlinear)
        warnings.warn(
            f"{where}: the scan is not near-linear over {lo:g} .. {hi:g} Hz for {names} (residual up to "
            f"{100 * rel[worst]:.3g} % of |Z| at {fc:g} Hz, limit {100 * rtol:g} %): a resonance near the "
            "fundamental; the fitted r, L do not represent the network there",
            NonlinearBandWarning, stacklevel=2,
        )
    return out


# --------------------------------------------------------------------------- CSV
_ENTRY = re.compile(r"^\s*Z(?:(\d+)_(\d+)|(\d)(\d))_(re|im)\s*$", re.IGNORECASE)


def write_scan_csv(scan: Scan, path) -> None:
    """Write a scan as CSV (layout in the module docstring; every entry, 17 significant digits)."""
    n = scan.n
    sep = "_" if n > 9 else ""
    cols = ["f_Hz"]
    data = [scan.f]
    for i in range(n):
        for j in range(n):
            cols += [f"Z{i + 1}{sep}{j + 1}_re", f"Z{i + 1}{sep}{j + 1}_im"]
            data += [scan.Z[:, i, j].real, scan.Z[:, i, j].imag]
    header = "# multi-port impedance scan, ports: " + ", ".join(f"{k + 1} = {p}" for k, p in enumerate(scan.ports))
    header += "; Z [Ohm], f [Hz]\n" + ",".join(cols)
    np.savetxt(path, np.column_stack(data), delimiter=",", header=header, comments="", fmt="%.17g")


def read_scan_csv(path, ports=None) -> Scan:
    """Read a scan exported as CSV (layout in the module docstring).

    Parameters
    ----------
    path : path
    ports : sequence of str, optional
        Port names; their number must match the file's (default: ``port1``, ``port2``, ... or the
        names in a ``# ... ports: 1 = A, 2 = B`` comment as :func:`write_scan_csv` writes it).

    Raises
    ------
    CaseError
        One line: a missing file, a header without the frequency or with an unknown column, a
        missing entry (neither ``Z_ij`` nor ``Z_ji``), a non-numeric value, a frequency that
        does not increase, or a scan that is not symmetric.
    """
    p = Path(path)
    lines = read_text(p, "scan file", CaseError, latin1=True).splitlines()
    comments = [ln for ln in lines if ln.lstrip().startswith("#")]
    rows = [(k + 1, ln) for k, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")]
    if len(rows) < 2:
        raise CaseError(f"{p.name}: a scan needs a header line and at least one data row")
    split, decimal_comma = _dialect(rows[0][1], rows[1][1])
    head = [c.strip() for c in split(rows[0][1])]
    if not head[0] or _ENTRY.match(head[0]) or not head[0].lower().startswith("f"):
        raise CaseError(f"{p.name}: the first column must be the frequency [Hz] (e.g. 'f_Hz'), got {head[0]!r}")
    entries = {}
    for c, name in enumerate(head[1:], start=1):
        m = _ENTRY.match(name)
        if not m:
            raise CaseError(f"{p.name}: column {c + 1} {name!r} is not 'Z<i><j>_re' or 'Z<i><j>_im'")
        i, j = (int(m.group(1)), int(m.group(2))) if m.group(1) else (int(m.group(3)), int(m.group(4)))
        key = (i - 1, j - 1, m.group(5).lower())
        if i < 1 or j < 1:
            raise CaseError(f"{p.name}: column {name!r}: port indices start at 1")
        if key in entries:
            raise CaseError(f"{p.name}: column {name!r} appears twice")
        entries[key] = c
    n = max(max(i, j) for i, j, _ in entries) + 1 if entries else 0
    if n == 0:
        raise CaseError(f"{p.name}: no impedance columns")
    for i in range(n):
        for j in range(i, n):
            for part in ("re", "im"):
                if (i, j, part) not in entries and (j, i, part) not in entries:
                    raise CaseError(f"{p.name}: entry Z{i + 1}{j + 1}_{part} is missing (neither Z{i + 1}{j + 1} "
                                    f"nor Z{j + 1}{i + 1} is given)")
    vals = []
    for lineno, ln in rows[1:]:
        parts = [v.strip() for v in split(ln)]
        if decimal_comma:
            parts = [v.replace(",", ".") for v in parts]
        if len(parts) != len(head):
            raise CaseError(f"{p.name}: line {lineno} has {len(parts)} values, the header {len(head)}")
        try:
            vals.append([float(v) for v in parts])
        except ValueError:
            raise CaseError(f"{p.name}: line {lineno} has a value that is not a number") from None
    a = np.array(vals)
    if not np.all(np.isfinite(a)):
        r, c = np.argwhere(~np.isfinite(a))[0]
        raise CaseError(f"{p.name}: line {rows[1 + r][0]}, column {head[c]!r} is not finite")
    f = a[:, 0]
    if np.any(f <= 0):
        raise CaseError(f"{p.name}: frequencies must be positive, got {f[f <= 0][0]:g} Hz")
    d = np.diff(f)
    if np.any(d <= 0):
        k = int(np.argmax(d <= 0))
        raise CaseError(f"{p.name}: frequency does not increase at line {rows[k + 2][0]} "
                        f"({f[k]:g} Hz then {f[k + 1]:g} Hz)")
    Z = np.full((len(f), n, n), np.nan, complex)
    for i in range(n):
        for j in range(n):
            re_c = entries.get((i, j, "re"), entries.get((j, i, "re")))
            im_c = entries.get((i, j, "im"), entries.get((j, i, "im")))
            Z[:, i, j] = a[:, re_c] + 1j * a[:, im_c]
    _check_symmetric(Z, f, p.name)
    if ports is None:
        ports = _ports_from_comments(comments, n)
    ports = tuple(str(x) for x in ports)
    if len(ports) != n:
        raise CaseError(f"{p.name}: the scan has {n} ports, {len(ports)} port names given ({', '.join(ports)})")
    return Scan(f, Z, ports)


def _dialect(header: str, first_row: str):
    """How a scan CSV separates its fields, and whether its numbers use a decimal comma.

    Commas (this project's layout), semicolons (PowerFactory and European spreadsheets, which
    then write ``0,5`` for 0.5), tabs, or runs of spaces; the header decides.
    """
    if ";" in header:
        sep = ";"
    elif "\t" in header:
        sep = "\t"
    elif "," in header:
        sep = ","
    else:
        return (lambda ln: ln.split()), "," in first_row
    return (lambda ln: ln.split(sep)), sep != "," and "," in first_row


def _ports_from_comments(comments, n: int) -> tuple:
    for c in comments:
        if "ports:" in c:
            tail = c.split("ports:", 1)[1].split(";")[0]
            names = {}
            for item in tail.split(","):
                if "=" in item:
                    k, v = item.split("=", 1)
                    try:
                        names[int(k.strip())] = v.strip()
                    except ValueError:
                        continue
            if sorted(names) == list(range(1, n + 1)):
                return tuple(names[k] for k in range(1, n + 1))
    return tuple(f"port{k + 1}" for k in range(n))
