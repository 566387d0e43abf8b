"""A plant's network as a description (buses, branches, cables, strings) and its nodal analysis.

A case file may describe the network instead of typing in the port matrices (docs/model.md,
"Multi-port frequency scan").  The description is reduced to the port model of paper eq. 9-10
(``R``, ``L``, ``E``) the way the paper does it (eq. 6-8): a multi-port impedance scan ``Z(f)``
seen from the converter ports with the grid source shorted, fitted around the fundamental
(:func:`solvers.network.scan.fit_scan`), and the open-circuit port voltages at the fundamental.

Elements, all referred to one voltage level (SI: Ohm, H, F, volts phase-to-neutral peak):

- *bus*: a node, named in ``[network] buses``; ground is implicit.
- *branch*: a series R-L element between two buses (a transformer, an overhead line, the grid's
  Thevenin impedance); ``parallel = N`` gives N identical units in parallel (R/N, L/N).
- *cable*: a cable of ``sections`` equal pi sections between two buses, given by its totals
  ``R``, ``L``, ``C`` (the series resistance and inductance and the shunt capacitance of the
  whole length; each section puts half of its capacitance at each of its ends).
- *shunt*: a capacitance ``C`` (and conductance ``G``) from a bus to ground.
- *grid*: the ideal voltage source ``v e^{j phase}`` at one bus (its impedance is a branch).
- *string*: ``units`` identical wind turbines aggregated per paper eq. 4 (currents x N, the
  turbine transformer's R and L / N) behind an equivalent collector cable to bus ``to``.  A
  string adds two buses, ``"<name>"`` (the aggregated turbines' terminal, its converter port)
  and ``"<name>/MV"`` (the transformers' other side), the transformer bank as a branch
  ``"<name>/transformer"`` and the cable as a cable ``"<name>/cable"``; its converter data
  are one turbine's (rating and currents are multiplied by ``units``).
- *converter port*: a ``[[converter]]`` table with a ``bus`` (a STATCOM, or a turbine
  aggregate modelled by hand).

Ports are the strings, in order, then the ``[[converter]]`` tables, in order.  With
``[network] equivalents`` several strings are merged into one machine equivalent (one port):
:mod:`solvers.network.equivalents`.

Nodal analysis: with ``n_b`` buses other than the grid bus, the nodal admittance matrix
``Y(f)`` (``n_b x n_b``) has the grid bus at ground potential (the source shorted) and
``Z_ports(f) = P^T Y(f)^{-1} P`` with ``P`` the bus-port incidence.  The open-circuit port
voltages solve ``Y(f0) V = y_g v_grid`` with every port current zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..plant.parts import DESCRIPTION_KEYS, CaseError, is_description
from ..ode.checks import number

__all__ = [
    "Branch", "Cable", "Shunt", "GridSource", "Port", "NetworkDescription",
    "parse_description", "is_description", "nodal_matrix", "port_scan", "open_circuit_voltages",
    "DESCRIPTION_KEYS", "default_frequencies", "MAX_SECTIONS",
]

_NETWORK_KEYS = DESCRIPTION_KEYS + ("equivalents", "fit_half_band", "fit_rtol")
_CONVERTER_KEYS = ("kp", "ki", "wmax", "imax", "id", "iq")


# --------------------------------------------------------------------------- elements
@dataclass(frozen=True)
class Branch:
    """A series R-L element.

    Attributes
    ----------
    name : str
    a, b : str
        The buses it joins.
    R : float
        Resistance [Ohm], >= 0.
    L : float
        Inductance [H], >= 0 (R and L not both zero).
    """

    name: str
    a: str
    b: str
    R: float
    L: float

    def admittance(self, f: np.ndarray) -> np.ndarray:
        """Series admittance at frequencies ``f`` [Hz] -> [S]."""
        return 1.0 / (self.R + 2j * np.pi * f * self.L)


@dataclass(frozen=True)
class Cable:
    """A cable as ``sections`` equal pi sections.

    Attributes
    ----------
    name : str
    a, b : str
    R, L, C : float
        Totals over the length: series resistance [Ohm], series inductance [H], shunt
        capacitance [F].
    sections : int
        Number of pi sections (>= 1); internal nodes are added between them.
    """

    name: str
    a: str
    b: str
    R: float
    L: float
    C: float
    sections: int = 1


@dataclass(frozen=True)
class Shunt:
    """A shunt from a bus to ground: capacitance ``C`` [F] and conductance ``G`` [S]."""

    name: str
    bus: str
    C: float
    G: float = 0.0


@dataclass(frozen=True)
class GridSource:
    """The ideal grid voltage source at ``bus``: ``v`` [V peak, phase to neutral], ``phase`` [rad]."""

    bus: str
    v: float
    phase: float = 0.0

    @property
    def phasor(self) -> complex:
        return self.v * complex(math.cos(self.phase), math.sin(self.phase))


@dataclass(frozen=True)
class Port:
    """A converter port: the bus it injects at and its converter's data.

    Attributes
    ----------
    name : str
    bus : str
    converter : dict
        ``kp`` [rad/(V s)], ``ki`` [rad/(V s^2)], ``wmax`` [rad/s], ``imax``, ``id``, ``iq``
        [A peak] of the (aggregated) converter at this port.
    string : bool
        Whether the port is a string of turbines (strings may be merged into equivalents).
    units : int
        Turbines in the string (1 for a converter port).
    """

    name: str
    bus: str
    converter: dict
    string: bool = False
    units: int = 1


@dataclass(frozen=True)
class NetworkDescription:
    """A validated network description (see the module docstring).

    Attributes
    ----------
    buses : tuple of str
        Every bus, the ones strings add included, and the grid bus.
    branches : tuple of Branch
    cables : tuple of Cable
    shunts : tuple of Shunt
    grid : GridSource
    ports : tuple of Port
        Strings first, then converter ports.
    frequency : float
        Fundamental f0 [Hz].
    grounded : tuple of str
        Buses bolted to ground (a fault at them), besides the grid bus (shorted for a scan).
    """

    buses: tuple
    branches: tuple
    cables: tuple
    shunts: tuple
    grid: GridSource
    ports: tuple
    frequency: float = 50.0
    grounded: tuple = ()

    @property
    def n_ports(self) -> int:
        return len(self.ports)

    @property
    def port_names(self) -> tuple:
        return tuple(p.name for p in self.ports)

    def short(self, bus: str) -> "NetworkDescription":
        """The same network with ``bus`` bolted to ground (a fault): a zero-impedance shunt."""
        if bus not in self.buses:
            raise CaseError(f"fault.short_bus: {bus!r} is not a bus of the network")
        if bus == self.grid.bus:
            raise CaseError(f"fault.short_bus: {bus!r} is the grid's ideal source bus, whose voltage the source holds: "
                            "a fault there changes nothing; fault a bus behind the grid impedance")
        return replace(self, grounded=self.grounded + (bus,))


# --------------------------------------------------------------------------- parsing
#: Most pi sections of one cable: each adds a bus to the nodal matrix of every scan frequency.
MAX_SECTIONS = 1000


def _num(where: str, v, *, minimum: float | None = 0.0, strict: bool = False) -> float:
    """A number field takes a number only (``true`` is not 1, ``"0.06e-3"`` is not a resistance)."""
    x = number(where, v, CaseError)
    if minimum is not None and (x < minimum or (strict and x <= minimum)):
        raise CaseError(f"{where} must be {'positive' if strict else 'non-negative'}, got {x:g}")
    return x


def _table(where: str, d, required, optional=()) -> dict:
    if not isinstance(d, dict):
        raise CaseError(f"{where} must be a table")
    missing = [k for k in required if k not in d]
    if missing:
        raise CaseError(f"{where} is missing field(s) {missing}")
    extra = set(d) - set(required) - set(optional)
    if extra:
        raise CaseError(f"{where} has unknown field(s) {sorted(extra)}")
    return d


def _tables(where: str, v) -> list:
    if v is None:
        return []
    if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
        raise CaseError(f"{where} must be an array of tables ([[{where}]])")
    return v


def parse_description(d: dict, source: str = "case") -> NetworkDescription:
    """Build and validate a network description from a case's nested dict (TOML layout).

    Parameters
    ----------
    d : dict
        The whole case: ``frequency``, ``[network]`` (``buses``, ``[network.grid]``,
        ``[[network.branch]]``, ``[[network.cable]]``, ``[[network.shunt]]``,
        ``[[network.string]]``) and ``[[converter]]`` tables with a ``bus``.
    source : str
        Name used in error messages (the file name).

    Raises
    ------
    CaseError
        One line naming the element: an unknown or repeated bus, an isolated bus, a bus with no
        series path to the grid source, a port on no bus or on the grid bus, a negative R, L or
        C, a branch with R = L = 0.
    """
    net = _table(f"{source}: network", d.get("network"), ("buses", "grid"), _NETWORK_KEYS)
    f0 = _num(f"{source}: frequency", d.get("frequency", 50.0), strict=True)
    buses = net["buses"]
    if not isinstance(buses, list) or not buses or not all(isinstance(b, str) for b in buses):
        raise CaseError(f"{source}: network.buses must be a non-empty list of bus names")
    seen: list[str] = []
    for b in buses:
        if b in seen:
            raise CaseError(f"{source}: bus {b!r} is listed twice in network.buses")
        seen.append(b)
    names: set[str] = set()

    def unique(kind: str, name: str) -> str:
        if name in names:
            raise CaseError(f"{source}: element name {name!r} is used twice ({kind})")
        names.add(name)
        return name

    def bus(where: str, b) -> str:
        if b not in seen:
            raise CaseError(f"{where}: bus {b!r} is not in network.buses")
        return b

    g = _table(f"{source}: network.grid", net["grid"], ("bus", "v"), ("phase",))
    grid = GridSource(bus(f"{source}: network.grid", g["bus"]), _num(f"{source}: network.grid.v", g["v"], strict=True),
                      _num(f"{source}: network.grid.phase", g.get("phase", 0.0), minimum=None))
    branches, cables, shunts, ports = [], [], [], []
    for k, b in enumerate(_tables("network.branch", net.get("branch"))):
        nm = unique("branch", str(b.get("name", f"branch{k + 1}")))
        w = f"{source}: branch {nm!r}"
        _table(w, b, ("from", "to", "R", "L"), ("name", "parallel"))
        par = _num(f"{w}.parallel", b.get("parallel", 1), strict=True)
        br = Branch(nm, bus(w, b["from"]), bus(w, b["to"]), _num(f"{w}.R", b["R"]) / par, _num(f"{w}.L", b["L"]) / par)
        branches.append(_check_series(w, br))
    for k, c in enumerate(_tables("network.cable", net.get("cable"))):
        nm = unique("cable", str(c.get("name", f"cable{k + 1}")))
        cables.append(_cable(f"{source}: cable {nm!r}", nm, c, bus))
    for k, s in enumerate(_tables("network.shunt", net.get("shunt"))):
        nm = unique("shunt", str(s.get("name", f"shunt{k + 1}")))
        w = f"{source}: shunt {nm!r}"
        _table(w, s, ("bus", "C"), ("name", "G"))
        shunts.append(Shunt(nm, bus(w, s["bus"]), _num(f"{w}.C", s["C"]), _num(f"{w}.G", s.get("G", 0.0))))
    for k, s in enumerate(_tables("network.string", net.get("string"))):
        nm = str(s.get("name", f"string{k + 1}"))
        w = f"{source}: string {nm!r}"
        _table(w, s, ("to", "units", "transformer", "cable", "converter"), ("name",))
        if nm in seen:
            raise CaseError(f"{w}: its bus name {nm!r} is already in network.buses")
        units = _num(f"{w}.units", s["units"], strict=True)
        if units != int(units):
            raise CaseError(f"{w}.units must be a whole number of turbines, got {units:g}")
        units = int(units)
        to = bus(w, s["to"])
        mv = f"{nm}/MV"
        if mv in seen:
            raise CaseError(f"{w} makes the bus {mv!r} (its transformers' medium-voltage side), which network.buses "
                            "already lists: rename that bus or the string")
        seen += [nm, mv]
        t = _table(f"{w}.transformer", s["transformer"], ("R", "L"))
        tr = Branch(unique("string", f"{nm}/transformer"), nm, mv,
                    _num(f"{w}.transformer.R", t["R"]) / units, _num(f"{w}.transformer.L", t["L"]) / units)
        branches.append(_check_series(f"{w}.transformer", tr))
        cables.append(_cable(f"{w}.cable", unique("string", f"{nm}/cable"), {**s["cable"], "from": mv, "to": to}, bus))
        conv = _converter(f"{w}.converter", s["converter"], ())
        for key in ("imax", "id", "iq"):
            conv[key] = units * conv[key]
        ports.append(Port(unique("string", nm), nm, conv, string=True, units=units))
    convs = d.get("converter")
    if not isinstance(convs, list) or not all(isinstance(c, dict) for c in convs):
        if convs is not None or not ports:
            raise CaseError(f"{source}: [[converter]] must be an array of tables")
        convs = []
    for k, c in enumerate(convs):
        nm = str(c.get("name", f"converter{k + 1}"))
        w = f"{source}: converter {nm!r}"
        if "bus" not in c:
            raise CaseError(f"{w} is missing field(s) ['bus'] (the bus of its port)")
        conv = _converter(w, {kk: v for kk, v in c.items() if kk != "bus"}, ("name",))
        conv.pop("name", None)
        ports.append(Port(unique("converter", nm), bus(w, c["bus"]), conv))
    if not ports:
        raise CaseError(f"{source}: the network has no converter port (no [[network.string]], no [[converter]])")
    for p in ports:
        if p.bus == grid.bus:
            raise CaseError(f"{source}: converter {p.name!r} is on the grid source bus {p.bus!r}: its port impedance is zero")
    desc = NetworkDescription(tuple(seen), tuple(branches), tuple(cables), tuple(shunts), grid, tuple(ports), f0)
    _check_topology(desc, source)
    return desc


def _check_series(where: str, br: Branch) -> Branch:
    if br.a == br.b:
        raise CaseError(f"{where} joins bus {br.a!r} to itself")
    if br.R == 0 and br.L == 0:
        raise CaseError(f"{where} has R = L = 0: a zero-impedance branch makes the nodal matrix singular (merge the buses)")
    return br


def _cable(where: str, nm: str, c, bus) -> Cable:
    _table(where, c, ("from", "to", "R", "L", "C"), ("name", "sections"))
    sec = _num(f"{where}.sections", c.get("sections", 1), strict=True)
    if sec != int(sec):
        raise CaseError(f"{where}.sections must be a whole number, got {sec:g}")
    if sec > MAX_SECTIONS:
        raise CaseError(f"{where}.sections = {int(sec)} is more than {MAX_SECTIONS} pi sections (each adds a bus to "
                        "the nodal matrix); a cable of a few km needs a few sections")
    cab = Cable(nm, bus(where, c["from"]), bus(where, c["to"]), _num(f"{where}.R", c["R"]), _num(f"{where}.L", c["L"]),
                _num(f"{where}.C", c["C"]), int(sec))
    _check_series(where, Branch(nm, cab.a, cab.b, cab.R, cab.L))
    return cab


def _converter(where: str, c, optional) -> dict:
    _table(where, c, _CONVERTER_KEYS, optional)
    out = {k: c[k] for k in optional if k in c}
    for k in _CONVERTER_KEYS:
        out[k] = _num(f"{where}.{k}", c[k], minimum=None)
    return out


def _series_elements(desc: NetworkDescription):
    for b in desc.branches:
        yield b.name, b.a, b.b
    for c in desc.cables:
        yield c.name, c.a, c.b


def _check_topology(desc: NetworkDescription, source: str) -> None:
    touched = {desc.grid.bus} | {p.bus for p in desc.ports}
    parent = {b: b for b in desc.buses}

    def root(b):
        while parent[b] != b:
            parent[b] = parent[parent[b]]
            b = parent[b]
        return b

    for _, a, b in _series_elements(desc):
        touched |= {a, b}
        parent[root(a)] = root(b)
    touched |= {s.bus for s in desc.shunts}
    for b in desc.buses:
        if b not in touched:
            raise CaseError(f"{source}: bus {b!r} is isolated (no branch, cable, shunt, grid or converter at it)")
    g = root(desc.grid.bus)
    for b in desc.buses:
        if root(b) != g:
            raise CaseError(f"{source}: bus {b!r} has no series path (branch or cable) to the grid source bus "
                            f"{desc.grid.bus!r}: the nodal matrix is singular at low frequency")


# --------------------------------------------------------------------------- nodal analysis
def default_frequencies(f0: float = 50.0, half_band: float = 5.0) -> np.ndarray:
    """Scan frequencies [Hz]: 1 Hz to 2 kHz (log-spaced) and 41 points over ``f0 +- half_band``."""
    band = np.linspace(f0 - half_band, f0 + half_band, 41)
    return np.unique(np.concatenate([np.geomspace(1.0, 2000.0, 241), band, [f0]]))


def _nodes(desc: NetworkDescription):
    """Node index of every bus (the grid bus, and a shorted bus, are ground: -1), internal cable nodes added."""
    grounded = {desc.grid.bus, *desc.grounded}
    idx, n = {}, 0
    for b in desc.buses:
        if b in grounded:
            idx[b] = -1
        else:
            idx[b], n = n, n + 1
    return idx, n


def nodal_matrix(desc: NetworkDescription, f) -> tuple[np.ndarray, np.ndarray, dict]:
    """Nodal admittance matrices with the grid source shorted.

    Parameters
    ----------
    desc : NetworkDescription
    f : array_like, shape (m,)
        Frequencies [Hz], positive.

    Returns
    -------
    Y : ndarray, shape (m, n_nodes, n_nodes), complex
        Nodal admittance matrix [S] of the nodes other than ground and the grid bus (cable
        sections add internal nodes at the end).
    y_grid : ndarray, shape (m, n_nodes), complex
        Admittance from each node to the grid bus [S] (the source's injection is
        ``y_grid * v_grid``).
    index : dict
        Node index of each bus (-1 for the grid bus and a shorted bus).
    """
    f = np.atleast_1d(np.asarray(f, dtype=np.float64))
    if f.ndim != 1 or not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise CaseError("scan frequencies must be positive and finite")
    idx, n = _nodes(desc)
    extra = sum(c.sections - 1 for c in desc.cables)
    N = n + extra
    Y = np.zeros((len(f), N, N), complex)
    yg = np.zeros((len(f), N), complex)
    grid_bus = desc.grid.bus
    w = 2 * np.pi * f

    def series(i: int, j: int, y: np.ndarray, i_grid: bool, j_grid: bool) -> None:
        if i >= 0:
            Y[:, i, i] += y
        if j >= 0:
            Y[:, j, j] += y
        if i >= 0 and j >= 0:
            Y[:, i, j] -= y
            Y[:, j, i] -= y
        if i >= 0 and j_grid:
            yg[:, i] += y
        if j >= 0 and i_grid:
            yg[:, j] += y

    def shunt(i: int, y: np.ndarray) -> None:
        if i >= 0:
            Y[:, i, i] += y

    for b in desc.branches:
        series(idx[b.a], idx[b.b], b.admittance(f), b.a == grid_bus, b.b == grid_bus)
    nxt = n
    for c in desc.cables:
        s = c.sections
        chain = [(idx[c.a], c.a == grid_bus)] + [(nxt + k, False) for k in range(s - 1)] + [(idx[c.b], c.b == grid_bus)]
        nxt += s - 1
        ys = 1.0 / (c.R / s + 1j * w * c.L / s)
        yc = 0.5j * w * c.C / s
        for (i, ig), (j, jg) in zip(chain[:-1], chain[1:]):
            series(i, j, ys, ig, jg)
            shunt(i, yc)
            shunt(j, yc)
    for sh in desc.shunts:
        shunt(idx[sh.bus], sh.G + 1j * w * sh.C)
    return Y, yg, idx


def _solve(Y: np.ndarray, rhs: np.ndarray, f: np.ndarray, desc, idx) -> np.ndarray:
    cond = np.linalg.cond(Y)
    bad = ~np.isfinite(cond) | (cond > 1e13)
    if bad.any():
        k = int(np.argmax(bad))
        # the node that the near-null vector lives on names the culprit
        _, _, vh = np.linalg.svd(Y[k])
        node = int(np.argmax(np.abs(vh[-1])))
        name = next((b for b, i in idx.items() if i == node), f"an internal node of a cable (index {node})")
        raise CaseError(f"the nodal matrix is singular at f = {f[k]:g} Hz (condition number {cond[k]:.3g}; "
                        f"bus {name!r} is the least determined: a lossless resonance or a floating part)")
    return np.linalg.solve(Y, rhs)


def _incidence(desc: NetworkDescription, idx: dict, N: int) -> np.ndarray:
    P = np.zeros((N, desc.n_ports))
    for k, p in enumerate(desc.ports):
        i = idx[p.bus]
        if i < 0:
            raise CaseError(f"converter {p.name!r} is on a grounded bus {p.bus!r}: its port impedance is zero")
        P[i, k] = 1.0
    return P


def port_scan(desc: NetworkDescription, f=None) -> "Scan":
    """Multi-port impedance scan seen from the converter ports, grid source shorted (paper eq. 7).

    Parameters
    ----------
    desc : NetworkDescription
    f : array_like, optional
        Frequencies [Hz] (default :func:`default_frequencies` around ``desc.frequency``).

    Returns
    -------
    solvers.network.scan.Scan
        ``Z[m, i, j]`` [Ohm], ports in ``desc.ports`` order.
    """
    from .scan import Scan

    f = default_frequencies(desc.frequency) if f is None else np.asarray(f, dtype=np.float64)
    Y, _, idx = nodal_matrix(desc, f)
    P = _incidence(desc, idx, Y.shape[1])
    X = _solve(Y, np.broadcast_to(P.astype(complex), (len(f),) + P.shape).copy(), f, desc, idx)
    Z = np.einsum("ni,mnj->mij", P, X)
    return Scan(f.copy(), 0.5 * (Z + np.swapaxes(Z, 1, 2)), desc.port_names)


def open_circuit_voltages(desc: NetworkDescription, f0: float | None = None) -> np.ndarray:
    """Open-circuit (Thevenin) voltage at each port at the fundamental, every port current zero.

    Parameters
    ----------
    desc : NetworkDescription
    f0 : float, optional
        Frequency [Hz] (default ``desc.frequency``).

    Returns
    -------
    ndarray, shape (n_ports,), complex
        ``d + j q`` in the system frame [V peak]; 0 where a shorted bus separates a port from
        the source.
    """
    f = np.array([desc.frequency if f0 is None else float(f0)])
    Y, yg, idx = nodal_matrix(desc, f)
    V = _solve(Y, (yg * desc.grid.phasor)[..., None], f, desc, idx)[0, :, 0]
    P = _incidence(desc, idx, Y.shape[1])
    return P.T @ V
