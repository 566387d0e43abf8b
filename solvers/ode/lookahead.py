"""A look ahead taken in parts: the fixed RK4 map of :meth:`ODESystem.lookahead_state`, stopped and resumed.

A surrogate's look ahead is ``steps`` classical RK4 steps over ``duration`` [s] from each point, a
fixed, smooth map of the point (:meth:`solvers.ODESystem.lookahead_state`).  A cascade of networks
reads the state part way along it (after 2, 5, 10 of its 20 steps) and lets only the rows it is
unsure of go on; those rows must then reach the state the whole look ahead reaches, by the same
arithmetic.  :func:`advance` is that map in parts: ``advance(system, begin(system, z), d, s, k)``
and then on to the end gives what one call gives, operation for operation, for any ``k``, and rows
may be dropped (:meth:`LookAheadState.take`) between the parts.

The schedule (:func:`schedule`): a staged system's switch instants before ``duration`` cut the look
ahead into segments, which share the steps by length, at least one each, so that the steps land on
each switch; the state crosses a switch through :meth:`ODESystem.jump` before the first step after
it, and at ``duration`` itself where that is a switch, as the integrator's does.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .checks import positive_int, positive_number
from .tableaux import RK4, rk_step

__all__ = ["LookAheadState", "schedule", "begin", "advance", "total_steps"]


@dataclass(frozen=True)
class LookAheadState:
    """Rows part way along a look ahead.

    Attributes
    ----------
    x : torch.Tensor, shape (batch, state_dim), float64
        The integration state.
    t : torch.Tensor, shape (batch,), float64
        Its time [s].
    stage : torch.Tensor, shape (batch,), int64
        Its stage.
    step : int
        RK4 steps taken (of :func:`total_steps`).
    """

    x: torch.Tensor
    t: torch.Tensor
    stage: torch.Tensor
    step: int

    def take(self, rows: torch.Tensor) -> "LookAheadState":
        """The rows ``rows`` (a bool mask or indices), at the same step."""
        return LookAheadState(self.x[rows], self.t[rows], self.stage[rows], self.step)

    @classmethod
    def cat(cls, parts: "list[LookAheadState]") -> "LookAheadState":
        """The rows of ``parts`` (all at one step) one after another."""
        steps = {p.step for p in parts}
        if len(steps) != 1:
            raise ValueError(f"the parts of a look ahead must be at one step, got steps {sorted(steps)}")
        return cls(torch.cat([p.x for p in parts]), torch.cat([p.t for p in parts]),
                   torch.cat([p.stage for p in parts]), steps.pop())


def schedule(system, duration: float, steps: int) -> tuple[tuple[float, float, int], ...]:
    """The look ahead's segments ``(start [s], end [s], steps)``: one per stage it passes through."""
    duration = positive_number("lookahead duration [s]", duration)
    steps = positive_int("lookahead steps", steps)
    ends = [float(s) for s in system.switch_times if s < duration] + [duration]
    out, start = [], 0.0
    for end in ends:
        out.append((start, end, max(1, round(steps * (end - start) / duration))))
        start = end
    return tuple(out)


def total_steps(system, duration: float, steps: int) -> int:
    """RK4 steps the whole look ahead takes (``steps`` for a system of one stage; at least one a segment)."""
    return sum(m for _, _, m in schedule(system, duration, steps))


def begin(system, z: torch.Tensor) -> LookAheadState:
    """The rows of points ``z`` (analysis coordinates) at the look ahead's start: t = 0, stage 0, no step."""
    z = torch.as_tensor(z, dtype=torch.float64)
    st = torch.zeros(z.shape[0], dtype=torch.long)
    t = torch.zeros(z.shape[0], dtype=torch.float64)
    return LookAheadState(system.to_state(z, t, st), t, st, 0)


def advance(system, state: LookAheadState, duration: float, steps: int, to_step: int) -> LookAheadState:
    """``state`` taken on to ``to_step`` steps of the look ahead of ``(duration [s], steps)``.

    At the last step the state is the one :meth:`ODESystem.lookahead_state` returns (after the
    switch, where the look ahead ends on one).  A row whose flow overflows carries non-finite
    numbers on.
    """
    plan = schedule(system, duration, steps)
    total = sum(m for _, _, m in plan)
    if isinstance(to_step, bool) or not isinstance(to_step, int) or not state.step <= to_step <= total:
        raise ValueError(f"to_step must be an integer from the state's {state.step} to the look ahead's "
                         f"{total} steps, got {to_step!r}")
    x, t, st = state.x, state.t, state.stage
    first = 0  # the segment's first step, of all the look ahead's
    for k, (start, end, m) in enumerate(plan):
        lo, hi = max(state.step, first), min(to_step, first + m)
        if lo < hi:
            if lo == first and k:  # the first step after a switch: the state crosses it first
                new = torch.full_like(st, k)
                x, st = system.jump(x, t, st, new), new
            h = torch.full_like(t, (end - start) / m)

            def f(tt, xx, st=st):
                return system.rhs(tt, xx, st)

            for _ in range(lo, hi):
                x = rk_step(RK4, f, t, x, h, f(t, x))[0]
                t = t + h
            if hi == first + m:
                t = torch.full_like(t, end)  # on the switch, not a sum of steps away from it
        first += m
    if to_step == total > state.step and duration in system.switch_times:  # ends on a switch
        x = system.jump(x, t, st, st + 1)
    return LookAheadState(x, t, st, to_step)
