"""The plant's right-hand side engines and how one is chosen (``PlantSystem``'s ``engine``).

``fused`` (default): :class:`solvers.plant.fused.FusedPlantRHS`, a few large tensor operations, eager.
``elementwise``: :meth:`solvers.plant.model.PlantSystem.rhs_elementwise`, the term-by-term form.
``compiled``: the fused form, with :func:`solvers.ode.integrator.integrate`'s loop body compiled
(:mod:`solvers.plant.compiled`).  The environment variable ``WPP_ROA_RHS`` gives the default, read
once, when a plant is built (:func:`resolve_engine`): a plant then keeps its engine, in this
process and in the workers it is sent to.
This module sits above both :mod:`solvers.plant.fused` and :mod:`solvers.plant.compiled`, so neither
imports the other back.
"""

from __future__ import annotations

import os

from .fused import _ENV, ENGINES, FusedPlantRHS, _warn_once
from .compiled import CompiledStep, RowsPlantRHS

__all__ = ["select_rhs", "resolve_engine", "ENGINES"]


class _Compiled(FusedPlantRHS):
    """The fused right-hand side, eager, plus the compiled loop and steps (:mod:`solvers.plant.compiled`).

    A compiled right-hand side alone still leaves the step a chain of passes over memory; the
    compiled unit is the loop's body, or the step where the body cannot be (dense output, an
    event without a rows form).  Right-hand sides outside steps (first stage, starting step,
    switches, dense output) run eagerly.
    """

    def __init__(self, system) -> None:
        super().__init__(system)
        self._kernels: dict[str, object] = {}

    def rk_kernel(self, tab):
        """The compiled step of ``tab`` (built once per tableau), or None where there is none."""
        if self.K != 1 or self.ramps or not (tab.adaptive and tab.fsal) or tab.b_err3 is not None:
            return None
        if tab.name not in self._kernels:
            self._kernels[tab.name] = CompiledStep(RowsPlantRHS(self), tab)
        return self._kernels[tab.name]


def resolve_engine(engine: str | None = None) -> str:
    """The engine's name: ``engine`` where given, else the environment variable ``WPP_ROA_RHS``, else ``"fused"``.

    Raises
    ------
    ValueError
        For an unknown ``engine``.  An unknown ``WPP_ROA_RHS`` warns once and gives ``"fused"``.
    """
    if engine is not None:
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES} (or None: WPP_ROA_RHS, else 'fused'), got {engine!r}")
        return engine
    eng = (os.environ.get(_ENV, "") or "fused").strip().lower()
    if eng not in ENGINES:
        _warn_once(f"engine:{eng}", f"{_ENV}={eng!r} is not one of {ENGINES}; using 'fused'")
        eng = "fused"
    return eng


def select_rhs(system, engine: str | None = None):
    """The right-hand side callable ``f(t, x, stage)`` of a plant system.

    Parameters
    ----------
    system : PlantSystem
    engine : {"fused", "elementwise", "compiled"}, optional
        Default: :func:`resolve_engine` (``WPP_ROA_RHS``, else ``"fused"``: eager, never compiles).
        ``"compiled"``: the fused form, with :func:`solvers.ode.integrator.integrate`'s loop compiled
        (:mod:`solvers.plant.compiled`; single-stage systems, others step eagerly).
    """
    eng = resolve_engine(engine)
    if eng == "elementwise":
        return system.rhs_elementwise
    return _Compiled(system) if eng == "compiled" else FusedPlantRHS(system)
