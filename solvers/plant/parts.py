"""The parts of a plant case: port network, converters, fault scenario, and their field checks.

Each part validates itself where it is built, and an error (:class:`CaseError`) names the field;
:mod:`solvers.plant.case` assembles them into a :class:`~solvers.plant.case.PlantCase`.

Units: SI, volts phase-to-neutral peak, amperes peak, referred to one voltage level.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..ode.checks import number, positive_number

__all__ = ["CaseError", "Network", "Converter", "Fault", "partial_fault", "fault_on_network", "CONVERTER_KINDS",
           "DEFAULT_FRT_GAIN"]


#: Largest case file read [bytes]; a real case is a few KiB.
MAX_CASE_BYTES = 1 << 20


class CaseError(ValueError):
    """A case field is missing or invalid; the message names the field."""


#: Keys of a ``[network]`` table that make it a network description rather than port matrices.
DESCRIPTION_KEYS = ("buses", "grid", "branch", "cable", "shunt", "string")


def is_description(network) -> bool:
    """Whether a ``[network]`` table is a description (buses, elements) rather than port matrices."""
    return isinstance(network, dict) and any(k in network for k in DESCRIPTION_KEYS)


#: Converter kinds: wind-turbine converters and STATCOMs get different fault-on currents.
CONVERTER_KINDS = ("wt", "statcom")
#: FRT gain K of ``iq = min(1 pu, K (1 - v))`` when a partial fault gives none [-].
DEFAULT_FRT_GAIN = 2.0


def _finite(name: str, v) -> float:
    return number(name, v, CaseError)


def _positive(name: str, v) -> float:
    return positive_number(name, v, CaseError)


def _array(name: str, v) -> np.ndarray:
    """A flat list of numbers (one per converter or port); nested lists, strings and booleans are refused."""
    items = v.tolist() if isinstance(v, np.ndarray) else v
    if not isinstance(items, (list, tuple)):
        items = [items]
    for x in items:
        if isinstance(x, (list, tuple)):
            raise CaseError(f"{name} must be a flat list of numbers, got a nested list {x!r}")
        if isinstance(x, (bool, str)) or x is None:
            raise CaseError(f"{name} must be a list of numbers, got entry {x!r}")
    try:
        return np.asarray(v, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise CaseError(f"{name} must be a list of numbers, got {v!r}") from None


def _unknown(d: dict, allowed, where: str) -> None:
    extra = set(d) - set(allowed)
    if extra:
        raise CaseError(f"{where} has unknown field(s) {sorted(extra)}")


def _matrix(name: str, m, n: int) -> np.ndarray:
    if isinstance(m, (list, tuple)):
        for row in m:
            for x in (row if isinstance(row, (list, tuple)) else [row]):
                if isinstance(x, (bool, str)) or x is None:
                    raise CaseError(f"{name} must be a numeric {n} x {n} matrix, got entry {x!r}")
    try:
        a = np.asarray(m, dtype=np.float64)
    except (TypeError, ValueError):
        raise CaseError(f"{name} must be a numeric {n} x {n} matrix") from None
    if a.shape != (n, n):
        raise CaseError(f"{name} must be {n} x {n} (one row and column per port), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise CaseError(f"{name} must be finite")
    if not np.allclose(a, a.T, rtol=1e-9, atol=0.0):
        i, j = np.argwhere(~np.isclose(a, a.T, rtol=1e-9, atol=0.0))[0]
        raise CaseError(f"{name} must be symmetric: {name}[{i},{j}] = {a[i, j]} but {name}[{j},{i}] = {a[j, i]}")
    return a


def _passive(name: str, a: np.ndarray, strict_diag: bool) -> None:
    d = np.diag(a)
    if strict_diag and np.any(d <= 0):
        k = int(np.argmax(d <= 0))
        raise CaseError(f"{name}[{k},{k}] must be positive, got {d[k]}")
    if not strict_diag and np.any(d < 0):
        k = int(np.argmax(d < 0))
        raise CaseError(f"{name}[{k},{k}] must not be negative, got {d[k]}")
    ev = np.linalg.eigvalsh(a)
    if ev.min() < -1e-12 * max(1.0, abs(ev).max()):
        raise CaseError(f"{name} must be positive semi-definite (a passive network), smallest eigenvalue {ev.min():.3g}")


@dataclass(frozen=True)
class Network:
    """Port model of the network seen by the converters (paper eq. 9-10).

    Attributes
    ----------
    R : ndarray, shape (n, n)
        Port resistances r_ij [Ohm], symmetric.
    L : ndarray, shape (n, n)
        Port inductances L_ij [H], symmetric positive semi-definite, positive diagonal.
    E : ndarray, shape (n,), complex
        Open-circuit (Thevenin) voltage at each port, d + j q in the system frame [V peak].
    """

    R: np.ndarray
    L: np.ndarray
    E: np.ndarray

    @classmethod
    def build(cls, R, L, E_d, E_q, n: int, where: str = "network") -> "Network":
        Rm = _matrix(f"{where}.R", R, n)
        Lm = _matrix(f"{where}.L", L, n)
        _passive(f"{where}.R", Rm, strict_diag=False)
        _passive(f"{where}.L", Lm, strict_diag=True)
        ed = _array(f"{where}.E_d", E_d)
        eq = _array(f"{where}.E_q", E_q)
        for nm, v in ((f"{where}.E_d", ed), (f"{where}.E_q", eq)):
            if v.shape != (n,):
                raise CaseError(f"{nm} must have {n} entries (one per port), got {v.size}")
            if not np.all(np.isfinite(v)):
                raise CaseError(f"{nm} must be finite")
        return cls(R=Rm, L=Lm, E=ed + 1j * eq)

    @property
    def n(self) -> int:
        return self.R.shape[0]

    def to_dict(self) -> dict:
        return {"R": self.R.tolist(), "L": self.L.tolist(), "E_d": self.E.real.tolist(), "E_q": self.E.imag.tolist()}


@dataclass(frozen=True)
class Converter:
    """A grid-following converter with a PLL (paper eq. 1, 5) and ideal current control.

    Attributes
    ----------
    name : str
    kp : float
        PLL proportional gain [rad/(V s)].
    ki : float
        PLL integral gain [rad/(V s^2)].
    wmax : float
        PLL frequency-deviation limit [rad/s].
    imax : float
        Current rating [A peak]; references must not exceed it.  For an aggregated converter
        (N units) it is N times one unit's rating, and it is the converter's 1 pu current.
    id, iq : float
        Operating current in the converter's PLL frame [A peak].
    kind : {"wt", "statcom"}
        What the converter is, which decides its fault-on currents in a partial fault
        (:func:`partial_fault`).  Default: ``"statcom"`` when the operating ``id`` is 0 (no
        active power), else ``"wt"``.
    """

    name: str
    kp: float
    ki: float
    wmax: float
    imax: float
    id: float
    iq: float
    kind: str | None = None

    def __post_init__(self) -> None:
        where = f"converter {self.name!r}"
        if self.kind is None:
            object.__setattr__(self, "kind", "statcom" if float(self.id) == 0.0 else "wt")
        if self.kind not in CONVERTER_KINDS:
            raise CaseError(f"{where}.kind must be one of {list(CONVERTER_KINDS)}, got {self.kind!r}")
        for f_ in ("kp", "ki", "wmax", "imax"):
            object.__setattr__(self, f_, _positive(f"{where}.{f_}", getattr(self, f_)))
        for f_ in ("id", "iq"):
            object.__setattr__(self, f_, _finite(f"{where}.{f_}", getattr(self, f_)))
        _check_current(f"{where}", self.id, self.iq, self.imax)


def _check_current(where: str, i_d: float, i_q: float, imax: float) -> None:
    mag = math.hypot(i_d, i_q)
    if mag > imax * (1 + 1e-9):
        raise CaseError(f"{where}: |current| = {mag:.6g} A exceeds imax = {imax:.6g} A")


@dataclass(frozen=True)
class Fault:
    """A fault scenario: fault-on network and currents, then the pre-fault network again with ramps.

    Attributes
    ----------
    network : Network
        Fault-on port model.
    id, iq : ndarray, shape (n,)
        Fault-on current references per converter [A peak].
    iq_post : ndarray, shape (n,)
        q-axis current right after clearing [A peak] (set at once).
    ramp_rate : ndarray, shape (n,)
        Rate at which id returns from its fault value to the operating value [A/s] (>= 0; 0 means
        a step back at clearing).
    retained_voltage : float or None
        POC voltage during the fault as a fraction of its pre-fault value [-], in [0, 1); None
        for a fault given only by its explicit network and currents.
    frt_gain : float or None
        FRT gain K of ``iq = min(1 pu, K (1 - v))`` [-] (>= 0); None where no partial fault.
    derived : tuple of str
        Which of ``network``, ``id``, ``iq`` were derived from ``retained_voltage`` and
        ``frt_gain`` (:func:`partial_fault`) rather than given; :meth:`to_dict` leaves them out
        so that a saved case derives them again.
    """

    network: Network
    id: np.ndarray
    iq: np.ndarray
    iq_post: np.ndarray
    ramp_rate: np.ndarray
    retained_voltage: float | None = None
    frt_gain: float | None = None
    derived: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        d = {}
        if self.retained_voltage is not None:
            d["retained_voltage"] = float(self.retained_voltage)
            d["frt_gain"] = float(self.frt_gain)
        for key in ("id", "iq"):
            if key not in self.derived:
                d[key] = getattr(self, key).tolist()
        d["iq_post"] = self.iq_post.tolist()
        d["ramp_rate"] = self.ramp_rate.tolist()
        if "network" not in self.derived:
            d["network"] = self.network.to_dict()
        return d


def _check_partial(retained_voltage, frt_gain) -> tuple[float, float]:
    v = _finite("fault.retained_voltage", retained_voltage)
    if not 0 <= v < 1:
        raise CaseError(f"fault.retained_voltage must lie in [0, 1) (a fraction of the pre-fault voltage), got {v}")
    k = _finite("fault.frt_gain", DEFAULT_FRT_GAIN if frt_gain is None else frt_gain)
    if k < 0:
        raise CaseError(f"fault.frt_gain must not be negative, got {k}")
    return v, k


def fault_on_network(network: Network, retained_voltage: float) -> Network:
    """The seed fault's network with a retained voltage: each port through its own branch to the POC.

    The common POC-to-grid branch is the off-diagonal part of the port matrices (a star
    network: every off-diagonal entry is that branch), so the fault-on matrices are
    ``diag(Z_kk - Z_c)`` with ``Z12 = 0``, and the open-circuit voltages are ``v`` times the
    pre-fault ones.

    Parameters
    ----------
    network : Network
        The pre-fault port model.
    retained_voltage : float
        v [-], in [0, 1).

    Raises
    ------
    CaseError
        For a single port (the POC-to-grid part is not known: give ``fault.network``) or a
        network whose off-diagonal entries differ (not a star at the POC).
    """
    n = network.n
    if n < 2:
        raise CaseError("fault.network must be given for a single-port case: the POC-to-grid branch is not known")
    off = ~np.eye(n, dtype=bool)
    zc = []
    for nm in ("R", "L"):
        m = getattr(network, nm)
        c = m[off]
        if not np.allclose(c, c[0], rtol=1e-9, atol=0.0):
            raise CaseError(
                f"fault.network must be given: network.{nm} has unequal off-diagonal entries, so the "
                "POC-to-grid branch shared by all ports is not defined"
            )
        zc.append(float(c[0]))
    R = np.diag(np.diag(network.R) - zc[0])
    L = np.diag(np.diag(network.L) - zc[1])
    E = float(retained_voltage) * network.E
    return Network.build(R, L, E.real, E.imag, n, "fault.network")


def partial_fault(network: Network, converters, retained_voltage: float = 0.0,
                  frt_gain: float | None = None) -> tuple[Network, np.ndarray, np.ndarray]:
    """Fault-on network and currents of a partial fault (paper eq. 3 with a voltage dip).

    Each wind-turbine converter injects ``iq = min(1 pu, K (1 - v))`` and, with reactive
    priority, ``id = sqrt(Imax^2 - iq^2)``; each STATCOM ``iq = 1 pu``, ``id = 0``.  1 pu and
    Imax are the converter's own rating ``imax`` (for an aggregated converter, N units' worth).
    The network is :func:`fault_on_network`.

    Parameters
    ----------
    network : Network
        Pre-fault port model.
    converters : sequence of Converter
    retained_voltage : float
        v [-], in [0, 1); 0 is the bolted fault.
    frt_gain : float, optional
        K [-], >= 0 (default :data:`DEFAULT_FRT_GAIN`).

    Returns
    -------
    network : Network
    id, iq : ndarray, shape (n,)
        Fault-on currents [A peak].
    """
    v, k = _check_partial(retained_voltage, frt_gain)
    i_d, i_q = [], []
    for c in converters:
        if c.kind == "statcom":
            i_d.append(0.0)
            i_q.append(c.imax)
        else:
            iq = min(1.0, k * (1.0 - v)) * c.imax
            i_q.append(iq)
            i_d.append(math.sqrt(max(c.imax**2 - iq**2, 0.0)))
    return fault_on_network(network, v), np.array(i_d), np.array(i_q)
