"""Per-sample stopping conditions of the integrator (:func:`solvers.ode.integrator.integrate`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from .status import Outcome

__all__ = ["Event"]


@dataclass(frozen=True)
class Event:
    """A per-sample stopping condition, checked at every accepted step and at the start.

    Parameters
    ----------
    name : str
    condition : callable, optional
        ``condition(t, z, stage) -> bool tensor (batch,)`` with ``t`` [s] and ``z`` in analysis
        coordinates ``(batch, dim)``; True stops that sample with status ``EVENT``.  Default: the
        ``rows`` form applied to the columns of ``z``.
    rows : (callable, tuple), optional
        The same condition on rows, ``fn(t, z_rows, stage, *args)`` for ``rows = (fn, args)``,
        where ``z_rows`` holds the ``dim`` coordinates as tensors ``(batch,)``: element-wise
        operations only, numbers that may change between calls passed in ``args`` as tensors.
        The compiled engine fuses this form into its loop (:mod:`solvers.plant.compiled`); with an
        event that has none, it steps in the eager loop.  Given with ``condition``, both must
        agree.
    indexed : bool
        The condition keeps memory per sample (:class:`solvers.ode.orbits.OrbitWatch`): it is called
        ``condition(t, z, stage, idx)`` with ``idx`` each row's index in the batch; such an event
        has no rows form (the eager loop runs).  A row whose step was rejected shows its last
        point again.
    outcome : Outcome
        What a run stopped by this event is (:class:`~solvers.ode.status.Outcome`: settled, a pole
        slip, a periodic orbit, ...), as labels report it; default ``OTHER_EVENT``.
    """

    name: str
    condition: Callable[..., torch.Tensor] | None = None
    rows: tuple[Callable[..., torch.Tensor], tuple] | None = None
    indexed: bool = False
    outcome: Outcome = Outcome.OTHER_EVENT

    def __post_init__(self) -> None:
        if not isinstance(self.outcome, Outcome):
            raise ValueError(f"event {self.name!r}: outcome must be a solvers.ode.status.Outcome, got {self.outcome!r}")
        if self.rows is not None:
            if not (isinstance(self.rows, tuple) and len(self.rows) == 2 and callable(self.rows[0])
                    and isinstance(self.rows[1], tuple)):
                raise ValueError(f"event {self.name!r}: rows must be a pair (function, tuple of arguments)")
            if self.condition is None:
                fn, args = self.rows
                object.__setattr__(self, "condition", lambda t, z, stage: fn(t, z.unbind(1), stage, *args))
        if not callable(self.condition):
            raise ValueError(f"event {self.name!r} needs a condition or its rows form")
        if self.indexed and self.rows is not None:
            raise ValueError(f"event {self.name!r}: an indexed condition has no rows form")

    def check(self, t: torch.Tensor, z: torch.Tensor, stage: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """The condition at the rows' points (``idx``: their indices in the batch)."""
        return self.condition(t, z, stage, idx) if self.indexed else self.condition(t, z, stage)
