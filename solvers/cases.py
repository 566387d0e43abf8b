"""Plant cases as data: the built-in seed case, TOML files, and their validation.

A :class:`PlantCase` holds everything that defines a converter plant on a multi-port network
(docs/model.md): the port matrices ``R``, ``L`` and open-circuit voltages ``E``, each converter's
PLL gains, frequency limit, current rating and operating currents, the analysis settings
(initial-region level, horizon, domain) and, optionally, a fault scenario.  Every field is
checked where the case is built, and an error names the field.

Units: SI, volts phase-to-neutral peak, amperes peak, referred to one voltage level.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from .checks import number, positive_number

__all__ = [
    "CaseError",
    "Network",
    "Converter",
    "Fault",
    "PlantCase",
    "partial_fault",
    "CONVERTER_KINDS",
    "seed_case",
    "load_case",
    "resolve_case",
    "save_case",
    "SEED",
]


class CaseError(ValueError):
    """A case field is missing or invalid; the message names the field."""


#: Converter kinds: wind-turbine converters and STATCOMs get different fault-on currents.
CONVERTER_KINDS = ("wt", "statcom")
#: FRT gain K of ``iq = min(1 pu, K (1 - v))`` when a partial fault gives none [-].
DEFAULT_FRT_GAIN = 2.0


def _finite(name: str, v) -> float:
    return number(name, v, CaseError)


def _positive(name: str, v) -> float:
    return positive_number(name, v, CaseError)


def _array(name: str, v) -> np.ndarray:
    items = v.tolist() if isinstance(v, np.ndarray) else v
    if not isinstance(items, (list, tuple)):
        items = [items]
    flat = []
    for x in items:
        flat.extend(x if isinstance(x, (list, tuple)) else [x])
    for x in flat:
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


@dataclass(frozen=True)
class PlantCase:
    """Everything that defines a plant study (docs/model.md).

    Attributes
    ----------
    name : str
    frequency : float
        System frequency f0 [Hz]; the frame rotates at w0 = 2 pi f0 [rad/s].
    network : Network
        Pre-fault (and post-fault) port model.
    converters : tuple of Converter
        One per port, in port order.
    level : float
        Initial-region level c of ``(z - z0)^T P (z - z0) <= c`` [-].
    horizon : float
        TLRoA horizon T [s].
    theta_halfwidth : float
        Domain half-width around each equilibrium angle [rad].
    w_fraction : float
        Domain half-width of each frequency as a fraction of its wmax [-], in (0, 1).
    fault : Fault or None
    """

    name: str
    frequency: float
    network: Network
    converters: tuple[Converter, ...]
    level: float = 1e-3
    horizon: float = 2.25
    theta_halfwidth: float = 2 * math.pi
    w_fraction: float = 0.95
    fault: Fault | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "converters", tuple(self.converters))
        if len(self.converters) < 1:
            raise CaseError("a case needs at least one converter")
        if len(self.converters) != self.network.n:
            raise CaseError(
                f"network has {self.network.n} ports but {len(self.converters)} converters are given"
            )
        names = [c.name for c in self.converters]
        if len(set(names)) != len(names):
            raise CaseError(f"converter names must be unique, got {names}")
        object.__setattr__(self, "frequency", _positive("frequency", self.frequency))
        object.__setattr__(self, "level", _positive("analysis.level", self.level))
        object.__setattr__(self, "horizon", _positive("analysis.horizon", self.horizon))
        object.__setattr__(self, "theta_halfwidth", _positive("analysis.theta_halfwidth", self.theta_halfwidth))
        wf = _finite("analysis.w_fraction", self.w_fraction)
        if not 0 < wf < 1:
            raise CaseError(f"analysis.w_fraction must lie in (0, 1), got {wf}")
        if self.fault is not None:
            n = self.n
            f = self.fault
            if f.network.n != n:
                raise CaseError(f"fault.network has {f.network.n} ports, the case has {n}")
            for nm in ("id", "iq", "iq_post", "ramp_rate"):
                v = getattr(f, nm)
                if np.asarray(v).shape != (n,):
                    raise CaseError(f"fault.{nm} must have {n} entries (one per converter)")
                if not np.all(np.isfinite(v)):
                    raise CaseError(f"fault.{nm} must be finite")
            if np.any(f.ramp_rate < 0):
                raise CaseError("fault.ramp_rate must not be negative")
            if f.retained_voltage is not None or f.frt_gain is not None:
                v, k = _check_partial(0.0 if f.retained_voltage is None else f.retained_voltage, f.frt_gain)
                object.__setattr__(f, "retained_voltage", v)
                object.__setattr__(f, "frt_gain", k)
            for k, c in enumerate(self.converters):
                _check_current(f"fault currents of converter {c.name!r}", f.id[k], f.iq[k], c.imax)
                _check_current(f"post-fault currents of converter {c.name!r}", c.id, f.iq_post[k], c.imax)

    @property
    def n(self) -> int:
        """Number of converters (ports)."""
        return len(self.converters)

    @property
    def w0(self) -> float:
        """Frame speed [rad/s]."""
        return 2 * math.pi * self.frequency

    def to_dict(self) -> dict:
        """Plain nested dict (the TOML layout)."""
        d = {
            "name": self.name,
            "frequency": self.frequency,
            "network": self.network.to_dict(),
            "converter": [asdict(c) for c in self.converters],
            "analysis": {
                "level": self.level,
                "horizon": self.horizon,
                "theta_halfwidth": self.theta_halfwidth,
                "w_fraction": self.w_fraction,
            },
        }
        if self.fault is not None:
            d["fault"] = self.fault.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict, source: str = "case") -> "PlantCase":
        """Build and validate a case from the nested-dict (TOML) layout."""
        if not isinstance(d, dict):
            raise CaseError(f"{source}: a case must be a table")
        from .network_case import case_dict_from_description, is_description  # imports this module

        if is_description(d.get("network")):  # a network description: reduce it to port matrices
            d = case_dict_from_description(d, source)
        _require(d, ("network", "converter"), source)
        convs = d["converter"]
        if not isinstance(convs, list) or not convs:
            raise CaseError(f"{source}: [[converter]] must be a non-empty array of tables")
        n = len(convs)
        net = d["network"]
        _require(net, ("R", "L", "E_d"), f"{source}: network")
        ports = len(net["R"]) if isinstance(net["R"], list) else None
        if ports is not None and ports != n and all(isinstance(r, list) and len(r) == ports for r in net["R"]):
            raise CaseError(
                f"{source}: network.R is {ports} x {ports} ({ports} ports) but {n} [[converter]] table(s) "
                f"are given: each port needs one converter"
            )
        _unknown(net, ("R", "L", "E_d", "E_q"), f"{source}: network")
        network = Network.build(net["R"], net["L"], net["E_d"], net.get("E_q", [0.0] * n), n)
        converters = []
        for k, c in enumerate(convs):
            if not isinstance(c, dict):
                raise CaseError(f"{source}: converter {k + 1} must be a table")
            nm = str(c.get("name", f"converter{k + 1}"))
            _require(c, ("kp", "ki", "wmax", "imax", "id", "iq"), f"{source}: converter {nm!r}")
            extra = set(c) - {"name", "kp", "ki", "wmax", "imax", "id", "iq", "kind"}
            if extra:
                raise CaseError(f"{source}: converter {nm!r} has unknown field(s) {sorted(extra)}")
            converters.append(Converter(nm, c["kp"], c["ki"], c["wmax"], c["imax"], c["id"], c["iq"], c.get("kind")))
        an = d.get("analysis", {})
        if not isinstance(an, dict):
            raise CaseError(f"{source}: analysis must be a table")
        _unknown(an, ("level", "horizon", "theta_halfwidth", "w_fraction"), f"{source}: analysis")
        extra = set(d) - {"name", "frequency", "network", "converter", "analysis", "fault"}
        if extra:
            raise CaseError(f"{source}: unknown top-level field(s) {sorted(extra)}")
        fault = None
        if "fault" in d:
            fd = d["fault"]
            partial = isinstance(fd, dict) and ("retained_voltage" in fd or "frt_gain" in fd)
            _require(fd, () if partial else ("network", "id", "iq"), f"{source}: fault")
            _unknown(fd, ("network", "id", "iq", "iq_post", "ramp_rate", "retained_voltage", "frt_gain"),
                     f"{source}: fault")
            derived = ()
            v_ret = k_frt = None
            if partial:
                v_ret, k_frt = _check_partial(fd.get("retained_voltage", 0.0), fd.get("frt_gain"))
                pnet, pid, piq = partial_fault(network, converters, v_ret, k_frt) if (
                    "network" not in fd or "id" not in fd or "iq" not in fd) else (None, None, None)
                derived = tuple(k for k in ("network", "id", "iq") if k not in fd)
            if "network" in fd:
                fn = fd["network"]
                _require(fn, ("R", "L", "E_d"), f"{source}: fault.network")
                _unknown(fn, ("R", "L", "E_d", "E_q"), f"{source}: fault.network")
                fnet = Network.build(fn["R"], fn["L"], fn["E_d"], fn.get("E_q", [0.0] * n), n, "fault.network")
            else:
                fnet = pnet

            def vec(key, default):
                v = _array(f"fault.{key}", fd.get(key, default))
                if v.shape != (n,):
                    raise CaseError(f"fault.{key} must have {n} entries (one per converter), got {v.size}")
                return v

            fault = Fault(
                network=fnet,
                id=vec("id", None) if "id" in fd else pid,
                iq=vec("iq", None) if "iq" in fd else piq,
                iq_post=vec("iq_post", [c.iq for c in converters]),
                ramp_rate=vec("ramp_rate", [0.0] * n),
                retained_voltage=v_ret,
                frt_gain=k_frt,
                derived=derived,
            )
        return cls(
            name=str(d.get("name", source)),
            frequency=d.get("frequency", 50.0),
            network=network,
            converters=tuple(converters),
            level=an.get("level", 1e-3),
            horizon=an.get("horizon", 2.25),
            theta_halfwidth=an.get("theta_halfwidth", 2 * math.pi),
            w_fraction=an.get("w_fraction", 0.95),
            fault=fault,
        )

    def with_(self, **changes) -> "PlantCase":
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)


def _require(d, keys, where: str) -> None:
    if not isinstance(d, dict):
        raise CaseError(f"{where} must be a table")
    missing = [k for k in keys if k not in d]
    if missing:
        raise CaseError(f"{where} is missing field(s) {missing}")


# --------------------------------------------------------------------------- the seed case
V_LL = 690.0
V_PK = V_LL * math.sqrt(2.0 / 3.0)          # 563.38 V
S_UNIT = 12e6
I_PK = S_UNIT / (1.5 * V_PK)                # 14.20 kA, one unit's 1 pu current
N_WT = 20


@dataclass(frozen=True)
class _SeedNumbers:
    wt_transformer: tuple[float, float] = (0.25e-3, 0.018e-3)   # per unit [Ohm, H]
    collector: tuple[float, float] = (0.008e-3, 0.30e-6)        # aggregate, at 690 V
    statcom_transformer: tuple[float, float] = (0.25e-3, 0.018e-3)
    poc_to_grid: tuple[float, float] = (0.06e-3, 1.6e-6)
    kp: float = 0.025
    ki: float = 1.5
    wmax: float = 2 * math.pi * 5
    ramp_pu_per_s: float = 2.0


SEED = _SeedNumbers()


def seed_case() -> PlantCase:
    """The paper's plant with the docs/model.md numbers: 20 aggregated 12 MVA type-4 WTs and a STATCOM.

    Port 1 is the aggregated WT bus, port 2 the STATCOM bus, both referred to 690 V.  Includes
    the seed fault (bolted three-phase fault at the POC, reactive-priority currents, 2 pu/s id
    ramp after clearing).
    """
    s = SEED
    (rt, lt), (rc, lc) = s.wt_transformer, s.collector
    (rs, ls), (rg, lg) = s.statcom_transformer, s.poc_to_grid
    R = [[rt / N_WT + rc + rg, rg], [rg, rs + rg]]
    L = [[lt / N_WT + lc + lg, lg], [lg, ls + lg]]
    net = Network.build(R, L, [V_PK, V_PK], [0.0, 0.0], 2)
    wt = Converter("WT", s.kp, s.ki, s.wmax, imax=N_WT * I_PK, id=N_WT * I_PK, iq=0.0)
    st = Converter("STATCOM", s.kp, s.ki, s.wmax, imax=I_PK, id=0.0, iq=I_PK)
    fault_net = Network.build(
        [[rt / N_WT + rc, 0.0], [0.0, rs]], [[lt / N_WT + lc, 0.0], [0.0, ls]], [0.0, 0.0], [0.0, 0.0], 2,
        "fault.network",
    )
    fault = Fault(
        network=fault_net,
        id=np.array([0.0, 0.0]),
        iq=np.array([N_WT * I_PK, I_PK]),
        iq_post=np.array([0.0, I_PK]),
        ramp_rate=np.array([N_WT * s.ramp_pu_per_s * I_PK, 0.0]),
    )
    return PlantCase(name="seed", frequency=50.0, network=net, converters=(wt, st), fault=fault)


# --------------------------------------------------------------------------- TOML
#: Largest case file read [bytes]; a real case is a few KiB.
MAX_CASE_BYTES = 1 << 20


def load_case(path) -> PlantCase:
    """Read and validate a case from a TOML file (layout: :meth:`PlantCase.to_dict`, or a network
    description, :mod:`solvers.network`).

    Raises
    ------
    CaseError
        If the file is missing, is not TOML, or a field is missing or invalid (named).
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            raw = fh.read(MAX_CASE_BYTES + 1)  # never more: /dev/zero is a "file" too
    except OSError as exc:
        raise CaseError(f"cannot read case file {p}: {exc.strerror}") from None
    if len(raw) > MAX_CASE_BYTES:
        raise CaseError(f"case file {p} is larger than {MAX_CASE_BYTES // 1024} KiB: not a case")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise CaseError(f"case file {p} is not UTF-8 text (a binary file?)") from None
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{p} is not valid TOML: {exc}") from None
    return PlantCase.from_dict(d, source=p.name)



def resolve_case(spec) -> PlantCase:
    """A case from its name or file: ``"seed"`` gives :func:`seed_case`, anything else is read
    as a TOML path with :func:`load_case`.

    Raises
    ------
    CaseError
        If ``spec`` is neither ``"seed"`` nor an existing file, or the file is not a valid case.
    """
    if spec == "seed":
        return seed_case()
    p = Path(spec)
    if not p.exists():
        raise CaseError(f"case {str(spec)!r} is neither 'seed' nor an existing file")
    return load_case(p)

def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml_table(lines: list[str], header: str, d: dict) -> None:
    lines.append(f"\n[{header}]")
    for k, v in d.items():
        if not isinstance(v, dict):
            lines.append(f"{k} = {_toml_value(v)}")
    for k, v in d.items():
        if isinstance(v, dict):
            _toml_table(lines, f"{header}.{k}", v)


def save_case(case: PlantCase, path) -> None:
    """Write a case as TOML (units as in :class:`PlantCase`); :func:`load_case` reads it back exactly."""
    d = case.to_dict()
    lines = [
        "# Plant case: SI units, volts phase-to-neutral peak, amperes peak.",
        f"name = {_toml_value(d['name'])}",
        f"frequency = {_toml_value(d['frequency'])}  # [Hz]",
    ]
    _toml_table(lines, "network", d["network"])
    for c in d["converter"]:
        lines.append("\n[[converter]]")
        for k, v in c.items():
            lines.append(f"{k} = {_toml_value(v)}")
    _toml_table(lines, "analysis", d["analysis"])
    if "fault" in d:
        _toml_table(lines, "fault", d["fault"])
    Path(path).write_text("\n".join(lines) + "\n")
