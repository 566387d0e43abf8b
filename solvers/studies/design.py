"""Studies: clearing times and stability across a plant's operating range; this module is their description.

A study varies fields of a case over a design (a full grid, or a scrambled Sobol sequence of
``n`` points) and asks, of every point, what :func:`~solvers.faults.clearing.clearing_windows` asks
of one: the stable clearing windows and the CCT (bracketed to ``tol``), with the post-fault
equilibrium and its eigenvalues, or "no equilibrium" where the operating point has none.  All
points are simulated together (:func:`~solvers.faults.batch.clearing_windows_many`).  This module reads
and checks the description (:class:`Study`); :mod:`solvers.studies.run` runs it and
:mod:`solvers.studies.table` holds its answer.

A study file is TOML beside its case::

    name = "pll-gains"
    case = "seed"                      # or a case file, relative to the study file

    [clearing]                         # as clearing_windows [s]; these are the defaults
    t_max = 1.2
    resolution = 0.01
    tol = 1e-4
    horizon = 10.0

    [design]
    kind = "grid"                      # every combination; "sobol": n points (a power of 2), seed

    [stable_share]                     # optional: the stable share of each point's domain box
    n = 2000                           # Monte-Carlo points per operating point
    kind = "tlroa"                     # or "roa"; seed = 0

    [ride_through]                     # optional: a grid code's profile (solvers.faults.ride_through)
    retained_voltage = 0.0             # the dip [-]
    duration = 0.15                    # held for [s]
    recovery = 1.35                    # linear recovery to 1 over [s]; frt_gain, steps, max_scale

    [[vary]]
    field = "converter.kp"             # every converter's kp; "converter.WT.kp": one converter's
    from = 0.0125
    to = 0.05
    n = 20                             # n >= 2; or: values = [...], each once; spacing = "log"

A field is a path into the case file's own layout (:meth:`~solvers.plant.case.PlantCase.to_dict`
for ``"seed"``, the file's tables otherwise): table keys, converters by name, list entries by
converter name or index (``fault.ramp_rate.WT``, ``network.branch.0.R``), and a path through
the converter list without a name sets every converter.  Each point's case is built and checked
as any case is: a value the model does not allow is refused, naming the point and the field.
"""

from __future__ import annotations

import copy
import math
import numbers
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..case_files import case_from_dict
from ..faults.clearing import check_resolution, check_seconds, clearing_grid
from ..network.reduction import read_case_dict
from ..faults.ride_through import RideThroughProfile
from ..ode.checks import positive_int, positive_number, read_text
from ..region.labels import KINDS, ROA_HORIZON
from ..plant.case import PlantCase, seed_case
from ..plant.parts import CaseError

__all__ = ["Study", "StudyError", "Vary", "load_study", "study_from_dict", "set_field", "MAX_STUDY_POINTS",
           "MAX_STUDY_BYTES"]

#: Most points of one study.
MAX_STUDY_POINTS = 100_000
#: Most memory a study's fault-on samples and post-fault batch may take [bytes] (a rough bound).
MAX_STUDY_BYTES = 4 * 2**30
#: Largest study file read [bytes].
MAX_STUDY_FILE_BYTES = 256 * 1024

#: Units of the case fields a study may vary, by the field's last key.
UNITS = {"kp": "rad/(V s)", "ki": "rad/(V s^2)", "wmax": "rad/s", "imax": "A", "id": "A", "iq": "A",
         "iq_post": "A", "ramp_rate": "A/s", "retained_voltage": "-", "frt_gain": "-", "frequency": "Hz",
         "R": "Ohm", "L": "H", "C": "F", "G": "S", "E_d": "V", "E_q": "V", "v": "pu", "level": "-"}

_TOP = {"name", "case", "clearing", "design", "vary", "stable_share", "ride_through"}
_RIDE = {"retained_voltage", "duration", "recovery", "frt_gain", "steps", "max_scale"}
_SHARE = {"n", "kind", "seed"}
_CLEARING = {"t_max", "resolution", "tol", "horizon"}
_DESIGN = {"kind", "n", "seed"}
_VARY = {"field", "values", "from", "to", "n", "spacing", "unit"}


class StudyError(CaseError):
    """A study description that cannot be run (named field, one line)."""


@dataclass(frozen=True)
class Vary:
    """One varied field: its values on a grid, or its range for a Sobol design.

    Attributes
    ----------
    field : str
        Path into the case's layout (module docstring).
    values : ndarray
        The grid values (for a Sobol design: the two ends of the range).
    unit : str
    spacing : {"linear", "log"}
    """

    field: str
    values: np.ndarray
    unit: str = ""
    spacing: str = "linear"


@dataclass(frozen=True)
class Study:
    """A study: the case, the varied fields, the design and the clearing-time settings [s]."""

    base: dict
    vary: tuple[Vary, ...]
    design: str = "grid"
    n: int | None = None
    seed: int = 0
    t_max: float = 1.2
    resolution: float = 0.01
    tol: float = 1e-4
    horizon: float = ROA_HORIZON
    name: str = "study"
    share_n: int | None = None
    share_kind: str = "tlroa"
    share_seed: int = 0
    profile: RideThroughProfile | None = None
    max_scale: float = 4.0

    def __post_init__(self) -> None:
        if not self.vary:
            raise StudyError(f"study {self.name!r}: nothing varies (give at least one [[vary]] table)")
        names = [v.field for v in self.vary]
        if len(set(names)) != len(names):
            raise StudyError(f"study {self.name!r}: a field varies twice ({sorted(f for f in names if names.count(f) > 1)[0]})")
        check_seconds(t_max=self.t_max, resolution=self.resolution, tol=self.tol, horizon=self.horizon)
        check_resolution(self.t_max, self.resolution)
        if self.design not in ("grid", "sobol"):
            raise StudyError(f"design.kind must be 'grid' or 'sobol', got {self.design!r}")
        n = self.n_points
        if n > MAX_STUDY_POINTS:
            raise StudyError(f"study {self.name!r} has {n:,} points, more than {MAX_STUDY_POINTS:,}: split it")
        self.check_memory(2 * len(self.base.get("converter", [])))

    @property
    def n_points(self) -> int:
        """Number of operating points."""
        if self.design == "sobol":
            return int(self.n)
        return int(np.prod([len(v.values) for v in self.vary]))

    def points(self) -> np.ndarray:
        """The design, ``(n_points, n_fields)``, in the fields' units (a grid varies the last field fastest)."""
        if self.design == "grid":
            mesh = np.meshgrid(*[v.values for v in self.vary], indexing="ij")
            return np.stack([m.reshape(-1) for m in mesh], axis=1)
        from scipy.stats import qmc

        u = qmc.Sobol(d=len(self.vary), scramble=True, seed=self.seed).random(int(self.n))
        cols = []
        for k, v in enumerate(self.vary):
            lo, hi = float(v.values[0]), float(v.values[-1])
            cols.append(np.exp(np.log(lo) + u[:, k] * (np.log(hi) - np.log(lo))) if v.spacing == "log"
                        else lo + u[:, k] * (hi - lo))
        return np.stack(cols, axis=1)

    def cases(self, points: np.ndarray | None = None) -> list[PlantCase]:
        """One checked case per point; a point the model does not allow is refused, naming it and its fields."""
        pts = self.points() if points is None else points
        out = []
        for i, row in enumerate(pts):
            d = copy.deepcopy(self.base)
            where = self.where(row)
            for v, x in zip(self.vary, row):
                set_field(d, v.field, float(x))
            try:
                out.append(case_from_dict(d, source=f"study {self.name!r} point {i} ({where})"))
            except CaseError as exc:
                raise StudyError(f"study {self.name!r}, point {i} ({where}): {exc}") from None
        return out

    def where(self, row) -> str:
        """A point's fields as text, ``"converter.kp = 0.02, converter.ki = 1.5"``."""
        return ", ".join(f"{v.field} = {x:g}" for v, x in zip(self.vary, row))

    def check_memory(self, n_states: int) -> None:
        """Refuse a study whose fault-on samples, first post-fault batch and plant families' coefficients (two
        stages of fused blocks per point, three copies while they are decomposed) would not fit in
        :data:`MAX_STUDY_BYTES`."""
        n_t = int(math.ceil(self.t_max / 1e-3)) + 1
        n_grid = len(clearing_grid(self.t_max, self.resolution))
        dim = n_states + 1
        n = max(n_states // 2, 1)
        block = (n + 4 * n * n + n) * (2 * (n + n * (n - 1) // 2) + 1)  # fused combinations x features, one stage
        need = self.n_points * (dim * 8 * (3 * n_t + 12 * n_grid) + 2 * 2 * block * 8 * 3)
        if need > MAX_STUDY_BYTES:
            raise StudyError(
                f"study {self.name!r} needs about {need / 2**30:.1f} GiB ({self.n_points:,} points x {n_grid} clearing "
                f"times on the grid, {n_t:,} fault-on samples each), more than {MAX_STUDY_BYTES / 2**30:.0f} GiB: "
                "take fewer points or a coarser resolution")


def set_field(d: dict, path: str, value: float) -> None:
    """Set the number at ``path`` in a case's nested dict (module docstring), in place; one-line errors."""
    names = [c.get("name") for c in d.get("converter", []) if isinstance(c, dict)]
    _set(d, path.split("."), value, path, names)


def _set(node, parts: list[str], value: float, path: str, names: list) -> None:
    key, rest = parts[0], parts[1:]
    if isinstance(node, list):
        if key in names and len(node) == len(names):
            idx = names.index(key)
        elif key.isdigit() and int(key) < len(node):
            idx = int(key)
        elif node and all(isinstance(x, dict) for x in node):  # through the list: every entry
            for x in node:
                _set(x, parts, value, path, names)
            return
        else:
            raise StudyError(f"field {path!r}: {key!r} is neither a converter ({', '.join(map(str, names))}) nor an "
                             f"index 0..{len(node) - 1}")
        if not rest:
            if not isinstance(node[idx], numbers.Real) or isinstance(node[idx], bool):
                raise StudyError(f"field {path!r} is not a number in the case")
            node[idx] = value
            return
        return _set(node[idx], rest, value, path, names)
    if not isinstance(node, dict) or key not in node:
        known = ", ".join(sorted(node)) if isinstance(node, dict) else "none"
        raise StudyError(f"field {path!r}: the case has no {key!r} here (it has: {known})")
    if not rest:
        if isinstance(node[key], list):
            raise StudyError(f"field {path!r} holds {len(node[key])} values: name one ({path}.{names[0] if names else 0})")
        if not isinstance(node[key], numbers.Real) or isinstance(node[key], bool):
            raise StudyError(f"field {path!r} is not a number in the case")
        node[key] = value
        return
    _set(node[key], rest, value, path, names)


def _vary(k: int, t, design: str) -> Vary:
    where = f"vary[{k}]"
    if not isinstance(t, dict):
        raise StudyError(f"{where} must be a table with field = ...")
    extra = set(t) - _VARY
    if extra:
        raise StudyError(f"{where}: unknown key {sorted(extra)[0]!r} (known: {', '.join(sorted(_VARY))})")
    if not isinstance(t.get("field"), str) or not t["field"]:
        raise StudyError(f"{where}: field must name a case field, e.g. field = \"converter.kp\"")
    name = t["field"]
    spacing = t.get("spacing", "linear")
    if spacing not in ("linear", "log"):
        raise StudyError(f"{where} ({name}): spacing must be 'linear' or 'log', got {spacing!r}")
    if "values" in t:
        if {"from", "to", "n"} & set(t):
            raise StudyError(f"{where} ({name}): give values or from/to/n, not both")
        if design == "sobol":
            raise StudyError(f"{where} ({name}): a Sobol design takes a range (from, to), not values")
        vals = t["values"]
        if not isinstance(vals, list) or not vals or not all(
                isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x) for x in vals):
            raise StudyError(f"{where} ({name}): values must be a non-empty list of finite numbers")
        values = np.asarray(vals, dtype=np.float64)
        u, count = np.unique(values, return_counts=True)
        if (count > 1).any():
            raise StudyError(f"{where} ({name}): values repeat ({', '.join(f'{x:g}' for x in u[count > 1])}), "
                             "which would give repeated rows: give each once")
    else:
        for key in ("from", "to"):
            x = t.get(key)
            if not isinstance(x, numbers.Real) or isinstance(x, bool) or not math.isfinite(x):
                raise StudyError(f"{where} ({name}): {key} must be a finite number, got {x!r}")
        lo, hi = float(t["from"]), float(t["to"])
        if spacing == "log" and (lo <= 0 or hi <= 0):
            raise StudyError(f"{where} ({name}): a log spacing needs from and to > 0")
        if design == "sobol":
            if "n" in t:
                raise StudyError(f"{where} ({name}): a Sobol design takes its n from [design]")
            values = np.array([lo, hi])
        else:
            n = positive_int(f"{where} ({name}): n", t.get("n"), StudyError)
            if n == 1:
                raise StudyError(f"{where} ({name}): n = 1 would keep from ({lo:g}) alone; a range from..to needs "
                                 f"n >= 2 (one value: values = [{lo:g}])")
            if lo == hi:
                raise StudyError(f"{where} ({name}): from and to are both {lo:g}, so its {n} values would be one value "
                                 f"(one value: values = [{lo:g}])")
            values = np.geomspace(lo, hi, n) if spacing == "log" else np.linspace(lo, hi, n)
    # the unit of the last key that names a quantity ("fault.ramp_rate.WT", "network.E_d.0")
    unit = t.get("unit", next((UNITS[k] for k in reversed(name.split(".")) if k in UNITS), ""))
    return Vary(name, values, str(unit), spacing)


def load_study(path) -> Study:
    """Read and check a study file (module docstring); one-line errors naming the key."""
    p = Path(path)
    text = read_text(p, "study file", StudyError, max_bytes=MAX_STUDY_FILE_BYTES)
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{p} is not valid TOML: {exc}") from None
    return study_from_dict(d, base_dir=p.parent, name=p.stem, path=p)


def study_from_dict(d: dict, base_dir=".", name: str = "study", *, path=None) -> Study:
    """A :class:`Study` from the nested dict of a study file; ``case`` paths are taken relative to ``base_dir``.

    ``path`` is the study file the dict was read from, if any: a ``case`` naming it, or naming any
    other study file, is refused as such.
    """
    extra = set(d) - _TOP
    if extra:
        raise StudyError(f"study: unknown key {sorted(extra)[0]!r} (known: {', '.join(sorted(_TOP))})")
    spec = d.get("case", "seed")
    if not isinstance(spec, str):
        raise StudyError(f"case must be 'seed' or a case file, got {spec!r}")
    if spec == "seed":
        base = seed_case().to_dict()
    else:
        cp = Path(spec) if Path(spec).is_absolute() else Path(base_dir) / spec
        if not cp.exists():
            raise StudyError(f"case {spec!r}: no such file (beside the study: {cp})")
        if path is not None and cp.resolve() == Path(path).resolve():
            raise StudyError(f"case {spec!r} points at the study file itself ({cp}): name a case file or 'seed'")
        base = read_case_dict(cp)
        if "vary" in base:
            raise StudyError(f"case {spec!r} is a study file (it has [[vary]]), not a case file ({cp})")
    clearing = d.get("clearing", {})
    design = d.get("design", {})
    share = d.get("stable_share", {})
    ride = d.get("ride_through", {})
    for nm, t, keys in (("clearing", clearing, _CLEARING), ("design", design, _DESIGN), ("stable_share", share, _SHARE),
                        ("ride_through", ride, _RIDE)):
        if not isinstance(t, dict):
            raise StudyError(f"[{nm}] must be a table")
        bad = set(t) - keys
        if bad:
            raise StudyError(f"[{nm}]: unknown key {sorted(bad)[0]!r} (known: {', '.join(sorted(keys))})")
    kind = design.get("kind", "grid")
    if kind not in ("grid", "sobol"):
        raise StudyError(f"design.kind must be 'grid' or 'sobol', got {kind!r}")
    n = positive_int("design.n", design.get("n"), StudyError) if kind == "sobol" else None
    if n is not None and n & (n - 1):
        up = 1 << n.bit_length()
        raise StudyError(f"design.n = {n} is not a power of 2, where a scrambled Sobol design is balanced: take {up} "
                         f"(or {up // 2})")
    for nm, t in (("design.seed", design), ("stable_share.seed", share)):
        if "seed" in t and (isinstance(t["seed"], bool) or not isinstance(t["seed"], int) or t["seed"] < 0):
            raise StudyError(f"{nm} must be a non-negative integer, got {t['seed']!r}")
    if kind == "grid" and "n" in design:
        raise StudyError("design.n belongs to a Sobol design; a grid's size is the product of the fields' n")
    vary = d.get("vary", [])
    if not isinstance(vary, list):
        raise StudyError("vary must be an array of tables ([[vary]])")
    given = [k for k in sorted(_CLEARING) if k in clearing]
    try:  # numbers only: true is not 1 s and "0.9" is not 0.9 s, as everywhere else
        times = dict(zip(given, check_seconds(**{k: clearing[k] for k in given})))
    except ValueError as exc:
        raise StudyError(f"[clearing]: {exc}") from None
    if share.get("kind", "tlroa") not in KINDS:
        raise StudyError(f"stable_share.kind must be one of {KINDS}, got {share['kind']!r}")
    shares = dict(share_n=positive_int("stable_share.n", share.get("n"), StudyError), share_kind=share.get("kind", "tlroa"),
                  share_seed=int(share.get("seed", 0))) if "stable_share" in d else {}
    if "ride_through" in d:  # an empty table is refused for its missing keys, not ignored
        try:
            shares["profile"] = RideThroughProfile(**{k: v for k, v in ride.items() if k != "max_scale"})
            shares["max_scale"] = positive_number("ride_through.max_scale [-]", ride.get("max_scale", 4.0), StudyError)
        except TypeError as exc:  # a missing key
            raise StudyError(f"[ride_through]: {exc}".replace("RideThroughProfile.__init__() ", "")) from None
        except ValueError as exc:
            raise StudyError(f"[ride_through]: {exc}") from None
    try:
        return Study(base, tuple(_vary(k, t, kind) for k, t in enumerate(vary)), kind, n,
                     int(design.get("seed", 0)), name=str(d.get("name", name)), **times, **shares)
    except ValueError as exc:
        if isinstance(exc, StudyError):
            raise
        raise StudyError(f"[clearing]: {exc}") from None
