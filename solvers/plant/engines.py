"""The plant's right-hand side engines and how one is chosen (``PlantSystem``'s ``engine``).

``fused`` (default): :class:`solvers.plant.fused.FusedPlantRHS`, a few large tensor operations, eager.
``elementwise``: :meth:`solvers.plant.model.PlantSystem.rhs_elementwise`, the term-by-term form.
``compiled``: the fused form, with :func:`solvers.ode.integrator.integrate`'s loop body compiled
(:mod:`solvers.plant.compiled`).  The environment variable ``WPP_ROA_RHS`` gives the default.
This module sits above both :mod:`solvers.plant.fused` and :mod:`solvers.plant.compiled`, so neither
imports the other back.
"""

from __future__ import annotations

import os

from .fused import _ENV, ENGINES, FusedPlantRHS, _warn_once
from .compiled import CompiledStep, RowsPlantRHS

__all__ = ["select_rhs", "ENGINES"]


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
        if self.K != 1 or self.ramps or not (tab.adaptive and tab.fsal):
            return None
        if tab.name not in self._kernels:
            self._kernels[tab.name] = CompiledStep(RowsPlantRHS(self), tab)
        return self._kernels[tab.name]


def select_rhs(system, engine: str | None = None):
    """The right-hand side callable ``f(t, x, stage)`` of a plant system.

    Parameters
    ----------
    system : PlantSystem
    engine : {"fused", "elementwise", "compiled"}, optional
        Default: the environment variable ``WPP_ROA_RHS``, else ``"fused"`` (eager, never compiles).
        ``"compiled"``: the fused form, with :func:`solvers.ode.integrator.integrate`'s loop compiled
        (:mod:`solvers.plant.compiled`; single-stage systems, others step eagerly).
    """
    eng = (engine or os.environ.get(_ENV, "") or "fused").strip().lower()
    if eng not in ENGINES:
        _warn_once(f"engine:{eng}", f"{_ENV}={eng!r} is not one of {ENGINES}; using 'fused'")
        eng = "fused"
    if eng == "elementwise":
        return system.rhs_elementwise
    return _Compiled(system) if eng == "compiled" else FusedPlantRHS(system)
