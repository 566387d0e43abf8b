"""The rules of one step of the integrator's loop, shared by its eager form and its compiled one.

Where a step must land, what the controller makes of its error, which status the checks of a
point give, and which status a sample has after its step.  :func:`solvers.ode.integrator.integrate`
runs them eagerly on ``(batch, dim)`` arrays; the compiled engine (:mod:`solvers.plant.compiled`)
traces the same functions into its loop on rows, so that both loops follow one set of rules.
Every argument that varies per sample is a tensor ``(batch,)``; nothing here depends on the
layout of the states.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from .controller import StepController
from .status import Status

__all__ = ["RUN", "landing", "control", "point_status", "step_status"]

RUN = int(Status.RUNNING)
_LAND_ULPS = 64 * torch.finfo(torch.float64).eps


def landing(h: torch.Tensor, tau: torch.Tensor, bound: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(lands, h_try)``: whether each step reaches ``bound`` and the step to try there [s].

    Within a few ulps of ``bound`` counts as landing, so accumulated round-off never leaves a
    sliver step; a landing step is shortened to end exactly on ``bound``.
    """
    remaining = bound - tau
    lands = h >= remaining - _LAND_ULPS * bound.abs().clamp_min(1.0)
    return lands, torch.where(lands, remaining, h)


def control(ctrl: StepController, h: torch.Tensor, h_try: torch.Tensor, lands: torch.Tensor, en: torch.Tensor,
            eprev, h_cap) -> tuple[torch.Tensor, torch.Tensor, object, torch.Tensor]:
    """``(accept, h_next, eprev_next, nonfinite)`` of an adaptive step from its error norm ``en``.

    ``h`` is the proposed step, ``h_try`` the one taken (shortened where it ``lands``): a step
    shortened to land on a switch or the end does not shrink the next proposal.  ``h_cap`` is
    the largest step [s] (a float or a 0-d tensor).
    """
    accept, h_next, eprev = ctrl.adapt(h_try, en, eprev)
    h_next = torch.where(accept & lands, torch.maximum(h_next, h), h_next).clamp_max(h_cap)
    return accept, h_next, eprev, ~torch.isfinite(en)


def point_status(escaped: torch.Tensor | None, hits: Sequence[torch.Tensor],
                 finite: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(code, event)`` of each point from its checks, in order of precedence.

    ``escaped``: outside the escape box (None: no box); ``hits``: each event's condition, the
    first that holds names the event; ``finite``: all coordinates finite (else ``NONFINITE``,
    whatever else holds).
    """
    code = torch.full(finite.shape, RUN, dtype=torch.int8)
    ev = torch.full(finite.shape, -1, dtype=torch.long)
    if escaped is not None:
        code = torch.where(escaped, int(Status.ESCAPED), code)
    for k, hit in enumerate(hits):
        hit = hit.to(torch.bool) & (code == RUN)
        code = torch.where(hit, int(Status.EVENT), code)
        ev = torch.where(hit, k, ev)
    return torch.where(finite, code, int(Status.NONFINITE)), ev


def step_status(code: torch.Tensor, ev: torch.Tensor, frozen: torch.Tensor | None, old_code: torch.Tensor,
                old_ev: torch.Tensor, reached_end: torch.Tensor, h_next: torch.Tensor, tau: torch.Tensor,
                nonfinite: torch.Tensor, steps: torch.Tensor, max_steps,
                adaptive: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """``(code, event)`` of each sample after its step.

    ``code``, ``ev``: :func:`point_status` at the sample's current point.  Frozen rows (stopped
    earlier, still in the working set) keep ``old_code`` and ``old_ev``; then a sample that reached
    the final time finishes, a running sample whose next step fell below the floor stops
    (``NONFINITE`` if its error was, else ``STEP_TOO_SMALL``), a fixed-step sample whose step was
    not finite stops ``NONFINITE``, and one past ``max_steps`` attempts stops ``MAX_STEPS``.
    """
    if frozen is not None:
        code, ev = torch.where(frozen, old_code, code), torch.where(frozen, old_ev, ev)
    code = torch.where(reached_end & (code == RUN), int(Status.FINISHED), code)
    running = code == RUN
    tiny = running & (h_next < 1e-13 * tau.abs().clamp_min(1.0))
    code = torch.where(tiny & nonfinite, int(Status.NONFINITE), code)
    code = torch.where(tiny & ~nonfinite, int(Status.STEP_TOO_SMALL), code)
    if not adaptive:
        code = torch.where(running & nonfinite, int(Status.NONFINITE), code)
    return torch.where((code == RUN) & (steps >= max_steps), int(Status.MAX_STEPS), code), ev
