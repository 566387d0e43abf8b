"""A basin problem as a Python file: the system, its known attractors, the horizon, the box to sample.

The form the field's users pose their systems in (pybasin's and bSTAB's case studies), read by
:func:`load_problem` and run by the ``roa basins`` command and from Python:

.. code-block:: python

    # duffing.py
    import math, torch

    def f(t, z):                      # batched: t (batch,), z (batch, dim) float64
        x, v = z[:, 0], z[:, 1]
        return torch.stack([v, -0.08 * v - x ** 3 + 0.2 * torch.cos(t)], 1)

    lower, upper = [-1.0, -0.5], [1.0, 1.0]      # the box: the cells' scale and where points are drawn
    names = ["x", "v"]
    forcing_period = 2 * math.pi                 # optional: stroboscopic samples
    horizon, transient = 1000.0, 900.0           # [s]
    known = {"y1": [-0.21, 0.02], ...}           # optional: templates, name -> a state that reaches it

A file gives either ``f`` with ``lower`` and ``upper`` (and optionally ``names``, ``units``,
``periodic``, ``escape``, ``forcing_period``, ``name``), or ``system``, an
:class:`~solvers.ode.system.ODESystem`.  Optional too: ``sample_lower`` / ``sample_upper``, the box
points are drawn from where it is not the system's (it may be flat in a coordinate: pybasin's
Lorenz box has z = 0); ``options``, more :func:`~solvers.region.attractors.attractor_labels`
options (``resolution``, ``phases``, ``rtol`` ...); and for a study over a parameter,
``system_at(value) -> ODESystem`` with ``parameter`` (its name) and ``values``; ``surrogate``, parameters
of the basin surrogate that learns it (:class:`surrogate.basin_model.BasinSurrogate`, e.g. ``{"fourier": 5}``
for a striped basin).
"""

from __future__ import annotations

import importlib.util
import re
import sys
import types
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..ode.checks import number, positive_int
from ..ode.system import ODESystem
from .attractors import AttractorLabels, attractor_labels
from .basins import BasinStudy, basin_stability_study

__all__ = ["BasinProblem", "load_problem"]

#: Names a problem file may define for the system it builds from ``f`` (passed to ODESystem).
SYSTEM_FIELDS = ("names", "units", "periodic", "escape", "forcing_period", "name")


@dataclass(frozen=True)
class BasinProblem:
    """A system, its templates and settings, and the box that points are drawn from.

    Attributes
    ----------
    system : ODESystem
    known : dict of str to ndarray
        Templates (may be empty: every attractor is then found).
    horizon, transient : float
        [s], as :func:`~solvers.region.attractors.attractor_labels` takes them.
    sample_lower, sample_upper : ndarray
        The box points are drawn from (``sample_lower == sample_upper`` in a flat coordinate).
    options : dict
        Further options of :func:`~solvers.region.attractors.attractor_labels`.
    source : str
        The file.
    system_at : callable or None
        ``system_at(value) -> ODESystem`` for a study over ``parameter``.
    parameter : str or None
    values : tuple of float
    surrogate : dict
        Parameters of the :class:`~surrogate.basin_model.BasinSurrogate` of this problem (may be empty).
    """

    system: ODESystem
    known: dict
    horizon: float
    transient: float
    sample_lower: np.ndarray = field(repr=False)
    sample_upper: np.ndarray = field(repr=False)
    options: dict = field(default_factory=dict)
    source: str = "problem"
    system_at: Callable | None = field(default=None, repr=False)
    parameter: str | None = None
    values: tuple = ()
    surrogate: dict = field(default_factory=dict)

    def sample(self, n: int, seed: int = 0) -> np.ndarray:
        """``n`` points drawn uniformly from the sample box (seeded), shape ``(n, dim)``."""
        n = positive_int("the number of points", n)
        rng = np.random.default_rng(seed)
        return self.sample_lower + rng.random((n, self.system.dim)) * (self.sample_upper - self.sample_lower)

    def labels(self, z, **overrides) -> AttractorLabels:
        """:func:`~solvers.region.attractors.attractor_labels` of ``z`` with this problem's settings (and
        ``overrides``)."""
        return attractor_labels(self.system, z, **self._options(overrides))

    def study(self, z, values=None, **overrides) -> BasinStudy:
        """Basin stability of ``z`` at each of ``values`` (default the file's) of the problem's parameter."""
        if self.system_at is None:
            raise ValueError(f"{self.source}: a study needs system_at(value) and parameter in the file")
        vals = self.values if values is None else values
        return basin_stability_study(self.system_at, vals, z, parameter=self.parameter or "parameter",
                                     **self._options(overrides))

    def _options(self, overrides: dict) -> dict:
        """The problem's :func:`~solvers.region.attractors.attractor_labels` options, ``overrides`` on top."""
        return {"horizon": self.horizon, "transient": self.transient, "known": self.known, **self.options,
                **overrides}


def _vector(v, dim, what: str, source: str) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{source}: {what} must be {dim} finite numbers, got {v!r}") from None
    if a.shape != (dim,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{source}: {what} must be {dim} finite numbers, got {v!r}")
    return a


def _number(ns: Mapping, key: str, source: str) -> float:
    return number(f"{source}: {key} [s]", ns.get(key))


def _import(p: Path) -> types.ModuleType:
    """The file as a module of its own (``basin_problem_<stem>``, in ``sys.modules``, so that torch.compile
    and pickling find its functions; pickled by value where cloudpickle is there, for worker processes)."""
    name = "basin_problem_" + re.sub(r"\W", "_", p.stem)
    spec = importlib.util.spec_from_file_location(name, p)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    try:
        import cloudpickle

        cloudpickle.register_pickle_by_value(module)
    except (ImportError, ValueError):
        pass
    return module


def load_problem(path) -> BasinProblem:
    """Read a basin problem from a Python file (module docstring: the fields it may define).

    Raises
    ------
    ValueError
        Naming the file and the field: no ``system`` nor ``f``, a box, template or horizon that is
        not valid, a study without ``parameter`` or ``values``; errors of ODESystem as it raises them.
    OSError
        Where the file cannot be read.
    """
    p = Path(path)
    source = str(p)
    if not p.is_file():
        raise OSError(f"{source}: no such problem file")
    ns = vars(_import(p))
    system = ns.get("system")
    if system is None:
        if not callable(ns.get("f")) or "lower" not in ns or "upper" not in ns:
            raise ValueError(f"{source}: define system (an ODESystem), or f(t, z) with lower and upper")
        extra = {k: ns[k] for k in SYSTEM_FIELDS if k in ns}
        extra.setdefault("name", p.stem)
        system = ODESystem(ns["f"], len(np.ravel(ns["lower"])), None, ns["lower"], ns["upper"], **extra)
    if not isinstance(system, ODESystem):
        raise ValueError(f"{source}: system must be an ODESystem, got {type(system).__name__}")
    known = ns.get("known") or {}
    if not isinstance(known, Mapping):
        raise ValueError(f"{source}: known must map attractor names to states, got {type(known).__name__}")
    known = {str(k): _vector(v, system.dim, f"known[{k!r}]", source) for k, v in known.items()}
    lo = _vector(ns.get("sample_lower", system.lower), system.dim, "sample_lower", source)
    hi = _vector(ns.get("sample_upper", system.upper), system.dim, "sample_upper", source)
    if np.any(hi < lo):
        raise ValueError(f"{source}: sample_upper must be >= sample_lower in every coordinate")
    options = ns.get("options") or {}
    if not isinstance(options, Mapping):
        raise ValueError(f"{source}: options must be a dict of attractor_labels options")
    surrogate = ns.get("surrogate") or {}
    if not isinstance(surrogate, Mapping) or not all(isinstance(k, str) for k in surrogate):
        raise ValueError(f"{source}: surrogate must be a dict of BasinSurrogate parameters")
    system_at = ns.get("system_at")
    values = tuple(float(v) for v in np.ravel(ns.get("values", ())))
    if system_at is not None and (not callable(system_at) or not isinstance(ns.get("parameter"), str) or not values):
        raise ValueError(f"{source}: a study needs system_at(value), parameter (its name) and values")
    return BasinProblem(system=system, known=known, horizon=_number(ns, "horizon", source),
                        transient=_number(ns, "transient", source), sample_lower=lo, sample_upper=hi,
                        options=dict(options), source=source, system_at=system_at,
                        parameter=ns.get("parameter"), values=values, surrogate=dict(surrogate))
