"""From a network description to a plant case: scan, machine equivalents, fit, open-circuit voltages.

:func:`reduce_network` runs the whole reduction of docs/model.md ("Multi-port frequency scan"):
the multi-port scan of the description's ports (:func:`solvers.network.description.port_scan`, or a
measured scan), the merge of strings into machine equivalents (:mod:`solvers.network.equivalents`), the
fit of paper eq. 8 (:func:`solvers.network.scan.fit_scan`) and the open-circuit port voltages at the
fundamental.  :func:`case_dict_from_description` turns a case dict whose ``[network]`` is a
description into today's port-matrix layout; :meth:`solvers.plant.case.PlantCase.from_dict` calls it,
so :func:`solvers.load_case` reads either form.

Case-file fields of a description besides the elements (:mod:`solvers.network.description`):

- ``[network] equivalents``: ``"each"`` (default), ``"one"``, a number or groups of string names
  (:func:`solvers.network.equivalents.group_ports`);
- ``[network] fit_half_band`` [Hz] (default 5) and ``fit_rtol`` [-] (default
  :data:`solvers.network.scan.FIT_RTOL`);
- ``[fault] short_bus``: a bolted fault at that bus; the fault-on port model is computed from
  the network with the bus grounded (instead of a typed-in ``[fault.network]``).  Per-converter
  fault vectors (``id``, ``iq``, ``iq_post``, ``ramp_rate``) are given per port of the
  description (strings, then converters) and summed over each equivalent.
"""

from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..plant.parts import MAX_CASE_BYTES, CaseError
from ..ode.checks import read_text
from .equivalents import group_ports, merged_converters, reduction_matrix
from .description import (NetworkDescription, default_frequencies, is_description, open_circuit_voltages,
                      parse_description, port_scan)
from .scan import FIT_RTOL, HALF_BAND, Scan, ScanFit, fit_scan

__all__ = ["ReducedNetwork", "reduce_network", "case_dict_from_description", "read_case_dict", "is_description"]

_FAULT_VECTORS = ("id", "iq", "iq_post", "ramp_rate")


@dataclass(frozen=True)
class ReducedNetwork:
    """A network description reduced to the port model of paper eq. 9-10.

    Attributes
    ----------
    description : NetworkDescription
    groups : tuple of tuple of str
        Description ports (names) merged into each case port.
    T : ndarray, shape (n_description_ports, n_ports)
        Merge weights (:func:`solvers.network.equivalents.reduction_matrix`).
    full_scan : Scan
        Scan of the description's ports [Ohm] (computed, or measured when given).
    scan : Scan
        Scan of the case's ports, ``T^T Z T`` [Ohm].
    fit : ScanFit
        Paper eq. 8 on ``scan``: ``R`` [Ohm], ``L`` [H], residuals.
    E : ndarray, shape (n_ports,), complex
        Open-circuit voltages at the fundamental, ``T^T E_full`` [V peak].
    converters : tuple of dict
        Converter tables of the case's ports (``name``, ``kp``, ``ki``, ``wmax``, ``imax``,
        ``id``, ``iq``).
    measured : bool
        Whether ``full_scan`` came from a measured scan.
    """

    description: NetworkDescription
    groups: tuple
    T: np.ndarray
    full_scan: Scan
    scan: Scan
    fit: ScanFit
    E: np.ndarray
    converters: tuple
    measured: bool = False

    @property
    def n(self) -> int:
        return len(self.converters)

    def network_dict(self) -> dict:
        """The ``[network]`` table in port-matrix form (``R``, ``L``, ``E_d``, ``E_q``)."""
        return {"R": self.fit.R.tolist(), "L": self.fit.L.tolist(), "E_d": self.E.real.tolist(),
                "E_q": self.E.imag.tolist()}


def reduce_network(desc: NetworkDescription, equivalents=None, scan: Scan | None = None, *,
                   half_band: float = HALF_BAND, rtol: float = FIT_RTOL, frequencies=None,
                   warn: bool = True, where: str = "network") -> ReducedNetwork:
    """Scan, merge into equivalents, fit (paper eq. 8) and compute the open-circuit voltages.

    Parameters
    ----------
    desc : NetworkDescription
    equivalents : see :func:`solvers.network.equivalents.group_ports`
    scan : Scan, optional
        A measured scan of the description's ports (strings, then converters), replacing the
        computed one; the open-circuit voltages still come from the description.
    half_band : float
        Fit band half-width [Hz].
    rtol : float
        Relative residual limit of a near-linear band [-].
    frequencies : array_like, optional
        Scan frequencies [Hz] (default :func:`solvers.network.description.default_frequencies`).
    warn : bool
        Warn (:class:`solvers.network.scan.NonlinearBandWarning`) where the band is not near-linear.
    where : str
        Name used in messages.

    Raises
    ------
    CaseError
        For a measured scan with another number of ports than the description, and the errors
        of the scan, grouping and fit.
    """
    f0 = desc.frequency
    measured = scan is not None
    if scan is None:
        f = default_frequencies(f0, half_band) if frequencies is None else frequencies
        full = port_scan(desc, f)
    else:
        if scan.n != desc.n_ports:
            raise CaseError(f"{where}: the scan has {scan.n} ports, the network {desc.n_ports} "
                            f"({', '.join(desc.port_names)})")
        full = Scan(scan.f, scan.Z, desc.port_names)
    diag = None
    if isinstance(equivalents, (int, np.integer)) and not isinstance(equivalents, bool):
        k = int(np.argmin(np.abs(full.f - f0)))
        diag = np.abs(np.einsum("ii->i", full.Z[k]))
    groups = group_ports(desc, equivalents, diag)
    T = reduction_matrix(desc, groups)
    convs = merged_converters(desc, groups)
    names = tuple(c["name"] for c in convs)
    red = full.congruence(T, names)
    fit = fit_scan(red, f0, half_band, rtol, warn=warn, where=f"{where} scan")
    E = T.T @ open_circuit_voltages(desc)
    return ReducedNetwork(desc, tuple(tuple(desc.ports[k].name for k in g) for g in groups), T, full, red, fit, E,
                          tuple(convs), measured)


def _options(net: dict, source: str):
    eq = net.get("equivalents")
    hb = net.get("fit_half_band", HALF_BAND)
    rt = net.get("fit_rtol", FIT_RTOL)
    try:
        hb, rt = float(hb), float(rt)
    except (TypeError, ValueError):
        raise CaseError(f"{source}: network.fit_half_band and network.fit_rtol must be numbers") from None
    if not hb > 0 or not rt > 0:
        raise CaseError(f"{source}: network.fit_half_band and network.fit_rtol must be positive")
    return eq, hb, rt


def case_dict_from_description(d: dict, source: str = "case", *, equivalents=None, scan: Scan | None = None,
                               warn: bool = True) -> dict:
    """A case dict with a network description -> the same case in port-matrix layout.

    Parameters
    ----------
    d : dict
        The case (TOML layout) whose ``[network]`` is a description.
    source : str
        Name used in messages.
    equivalents : optional
        Overrides ``[network] equivalents``.
    scan : Scan, optional
        A measured scan of the description's ports (see :func:`reduce_network`).
    warn : bool
        Warn where the fit band is not near-linear.

    Returns
    -------
    dict
        ``network`` = ``{R, L, E_d, E_q}``, ``converter`` = one table per case port, the fault
        (if any) with its ``network`` computed from ``short_bus`` and its vectors summed over
        each equivalent; every other field as given.
    """
    desc = parse_description(d, source)
    eq, hb, rt = _options(d["network"], source)
    if equivalents is not None:
        eq = equivalents
    red = reduce_network(desc, eq, scan, half_band=hb, rtol=rt, warn=warn, where=source)
    out = {k: copy.deepcopy(v) for k, v in d.items() if k not in ("network", "converter", "fault")}
    out["network"] = red.network_dict()
    out["converter"] = [dict(c) for c in red.converters]
    if "fault" in d:
        out["fault"] = _fault(d["fault"], desc, red, source)
    return out


def _fault(fd, desc: NetworkDescription, red: ReducedNetwork, source: str) -> dict:
    if not isinstance(fd, dict):
        raise CaseError(f"{source}: fault must be a table")
    fd = copy.deepcopy(fd)
    n_full = desc.n_ports
    for key in _FAULT_VECTORS:
        v = fd.get(key)
        if isinstance(v, list):
            if len(v) != n_full:
                raise CaseError(f"{source}: fault.{key} must have {n_full} entries (one per port of the network: "
                                f"{', '.join(desc.port_names)}), got {len(v)}")
            a = np.asarray(v, dtype=np.float64)
            fd[key] = [float(a[[desc.port_names.index(nm) for nm in g]].sum()) for g in red.groups]
    if "short_bus" in fd:
        if "network" in fd:
            raise CaseError(f"{source}: fault has both short_bus and a network table; give one")
        partial = [k for k in ("retained_voltage", "frt_gain") if k in fd]
        if partial:
            given = " and fault.".join(partial)
            raise CaseError(f"{source}: fault.short_bus is a bolted fault at that bus, so fault.{given} cannot be "
                            "given with it: give short_bus with id and iq, or retained_voltage without it")
        bus = fd.pop("short_bus")
        faulted = desc.short(str(bus))
        f = red.full_scan.f if not red.measured else default_frequencies(desc.frequency, red.fit.half_band)
        full = port_scan(faulted, f)
        fit = fit_scan(full.congruence(red.T, red.scan.ports), desc.frequency, red.fit.half_band, red.fit.rtol,
                       where=f"{source} fault-on scan")
        E = red.T.T @ open_circuit_voltages(faulted)
        fd["network"] = {"R": fit.R.tolist(), "L": fit.L.tolist(), "E_d": E.real.tolist(), "E_q": E.imag.tolist()}
    return fd


def read_case_dict(path) -> dict:
    """The nested dict of a case TOML file (either form), with one-line errors."""
    p = Path(path)
    text = read_text(p, "case file", CaseError, max_bytes=MAX_CASE_BYTES)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{p} is not valid TOML: {exc}") from None
