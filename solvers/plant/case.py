"""Plant cases as data: the built-in seed case, its TOML layout, and their validation (the parts a
case is made of, network, converters and fault, live in :mod:`solvers.plant.parts`).

A :class:`PlantCase` holds everything that defines a converter plant on a multi-port network
(docs/model.md): the port matrices ``R``, ``L`` and open-circuit voltages ``E``, each converter's
PLL gains, frequency limit, current rating and operating currents, the analysis settings
(initial-region level, horizon, domain) and, optionally, a fault scenario.  Every field is
checked where the case is built, and an error names the field.

Units: SI, volts phase-to-neutral peak, amperes peak, referred to one voltage level.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from ..region.labels import DEFAULT_HORIZON
from .parts import (  # the parts, re-exported: a case's fields are read from here
    CONVERTER_KINDS, DEFAULT_FRT_GAIN, CaseError, Converter, Fault, Network, _array, _check_current,
    _check_partial, _finite, _positive, _unknown, fault_on_network, is_description, partial_fault,
)

__all__ = [
    "CaseError",
    "Network",
    "Converter",
    "Fault",
    "PlantCase",
    "partial_fault",
    "fault_on_network",
    "CONVERTER_KINDS",
    "DEFAULT_FRT_GAIN",
    "seed_case",
    "save_case",
    "SEED",
]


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
    horizon: float = DEFAULT_HORIZON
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
        """Build and validate a case from the nested-dict (TOML) layout of port matrices (a network
        description is reduced to them by :func:`solvers.case_from_dict`)."""
        if not isinstance(d, dict):
            raise CaseError(f"{source}: a case must be a table")
        if is_description(d.get("network")):
            raise CaseError(f"{source}: [network] is a network description, not port matrices: read it with "
                            "solvers.case_from_dict or solvers.load_case")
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
                explicit = [k for k in ("network", "id", "iq") if k in fd]
                if explicit:
                    given = [k for k in ("retained_voltage", "frt_gain") if k in fd]
                    raise CaseError(
                        f"{source}: fault.{' and fault.'.join(given)} derive the fault-on network, id and iq, so "
                        f"fault.{', fault.'.join(explicit)} cannot be given with them: describe the fault either "
                        "way, not both"
                    )
                pnet, pid, piq = partial_fault(network, converters, v_ret, k_frt)
                derived = ("network", "id", "iq")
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
            horizon=an.get("horizon", DEFAULT_HORIZON),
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
