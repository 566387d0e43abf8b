"""Per-sample step-size control for embedded Runge-Kutta pairs."""

from __future__ import annotations

from dataclasses import dataclass

import torch

__all__ = ["StepController", "error_norm", "initial_step"]


def error_norm(err, x0: torch.Tensor, x1: torch.Tensor, rtol: float, atol: float) -> torch.Tensor:
    """RMS of the local error scaled by ``atol + rtol * max(|x0|, |x1|)``, per sample, shape (batch,).

    ``err`` may be DOP853's pair ``(err5, err3)`` of fifth- and third-order estimates: then, as in
    Hairer's code, ``e5 / sqrt(n (e5 + 0.01 e3))`` with ``e5``, ``e3`` the sums of the squared scaled
    estimates (``|h|`` is in them), which behaves like the fifth-order error where the two agree and
    keeps the controller from trusting a fifth-order estimate that vanishes by accident.
    """
    scale = torch.maximum(x0.abs(), x1.abs()).mul_(rtol).add_(atol)
    if isinstance(err, tuple):
        e5 = (err[0] / scale).square_().sum(dim=1)
        e3 = (err[1] / scale).square_().sum(dim=1)
        denom = (e5 + 0.01 * e3).mul_(x0.shape[1])
        return torch.where(denom > 0, e5 / denom.sqrt().clamp_min(1e-300), torch.zeros_like(e5))
    return (err / scale).square_().mean(dim=1).sqrt_()


def initial_step(f, t, x, f0, order: int, rtol: float, atol: float, h_max: torch.Tensor) -> torch.Tensor:
    """Hairer, Norsett & Wanner's starting step (Solving ODEs I, II.4), per sample [s]."""
    scale = x.abs().mul(rtol).add_(atol)
    d0 = (x / scale).square().mean(dim=1).sqrt()
    d1 = (f0 / scale).square().mean(dim=1).sqrt()
    h0 = torch.where((d0 < 1e-5) | (d1 < 1e-5), torch.full_like(d0, 1e-6), 0.01 * d0 / d1)
    h0 = torch.minimum(h0, h_max)
    x1 = torch.addcmul(x, h0.unsqueeze(1), f0)
    f1 = f(t + h0, x1)
    d2 = ((f1 - f0) / scale).square().mean(dim=1).sqrt() / h0
    dmax = torch.maximum(d1, d2)
    h1 = torch.where(
        dmax <= 1e-15,
        torch.maximum(torch.full_like(h0, 1e-6), h0 * 1e-3),
        (0.01 / dmax) ** (1.0 / order),
    )
    h = torch.minimum(torch.minimum(100 * h0, h1), h_max)
    return torch.where(torch.isfinite(h) & (h > 0), h, torch.full_like(h, 1e-6))


@dataclass(frozen=True)
class StepController:
    """Step-size controller ``h_new = h * clamp(safety * err**(-a) * err_prev**beta, fmin, fmax)``.

    With ``beta = 0`` it is the integral controller (``a = 1/order``); with ``beta > 0`` the
    proportional-integral one of Hairer & Wanner's DOPRI5 (``a = 1/order - 0.75 beta``, ``err_prev``
    the error norm of the sample's last accepted step, at least 1e-4), which damps the grow/reject
    cycle of the integral controller.  A rejected step always uses the integral factor, capped at 1.

    Parameters
    ----------
    rtol, atol : float
        Relative and absolute tolerances on the integration state.
    order : int
        Order used in the exponent (the lower order of the pair plus one).
    safety, factor_min, factor_max : float
        The usual safety factor and step-change limits.
    beta : float
        Weight of the previous error (0: integral control; Hairer & Wanner use 0.04).
    """

    rtol: float
    atol: float
    order: int = 5
    safety: float = 0.9
    factor_min: float = 0.2
    factor_max: float = 10.0
    beta: float = 0.0

    def __post_init__(self) -> None:
        for name in ("rtol", "atol"):
            v = getattr(self, name)
            if not (v > 0 and v < 1):
                raise ValueError(f"{name} must lie in (0, 1), got {v!r}")

    def adapt(self, h: torch.Tensor, err: torch.Tensor,
              err_prev: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(accept, h_next, err_prev_next)`` per sample from the error norm ``err`` (NaN rejects).

        ``err_prev``: the error norm of each sample's last accepted step (None: 1e-4, as at the
        start); ``err_prev_next`` is what to pass at the sample's next step (always None for
        integral control, which does not use it).
        """
        finite = torch.isfinite(err)
        accept = finite & (err <= 1.0)
        e = torch.where(finite, err, torch.full_like(err, 1e10)).clamp_min(1e-10)
        integral = self.safety * e.pow(-1.0 / self.order)
        if self.beta <= 0:
            factor = torch.where(accept, integral, integral.clamp_max(1.0))  # never grow after a rejection
            return accept, h * factor.clamp(self.factor_min, self.factor_max), None
        if err_prev is None:
            err_prev = torch.full_like(e, 1e-4)
        pi = self.safety * e.pow(0.75 * self.beta - 1.0 / self.order) * err_prev.pow(self.beta)
        factor = torch.where(accept, pi, integral.clamp_max(1.0)).clamp(self.factor_min, self.factor_max)
        return accept, h * factor, torch.where(accept, e.clamp_min(1e-4), err_prev)
