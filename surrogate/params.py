"""The estimator's hyperparameters and fit arguments, checked where they enter (one-line errors)."""

from __future__ import annotations

import math

import numpy as np
import torch

from .domain import MAX_OCTAVES, OUT_OF_DOMAIN, n_network_inputs
from .ensemble import ACTIVATIONS

__all__ = ["check_params", "check_lookahead", "lookahead_of", "as_weights", "check_warm_compatible"]


def check_params(est, *, fit: bool = False) -> None:
    """Every hyperparameter of the :class:`~surrogate.estimator.StabilitySurrogate` ``est``, checked; with
    ``fit``, also what fitting needs beyond them (a look ahead's system; a loaded model may lack it)."""
    if est.out_of_domain not in OUT_OF_DOMAIN:
        raise ValueError(f"out_of_domain must be one of {OUT_OF_DOMAIN}, got {est.out_of_domain!r}")
    if est.activation not in ACTIVATIONS:
        raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {est.activation!r}")
    for name in ("n_members", "epochs", "batch_size", "chunk_size", "patience"):
        v = getattr(est, name)
        if int(v) != v or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    if est.train_threads is not None and (int(est.train_threads) != est.train_threads or est.train_threads < 1):
        raise ValueError(f"train_threads must be a positive integer or None, got {est.train_threads!r}")
    if isinstance(est.fourier, bool) or not isinstance(est.fourier, (int, np.integer)) or not (
            0 <= est.fourier <= MAX_OCTAVES):  # beyond, 2^k pi x has no float32 digits left
        raise ValueError(f"fourier must be a whole number of octaves in 0..{MAX_OCTAVES}, got {est.fourier!r}")
    lookahead = getattr(est, "lookahead", None)  # the basin surrogate has no look ahead
    check_lookahead(lookahead, getattr(est, "lookahead_steps", 1), est.system)
    if fit and lookahead is not None and est.system is None:
        raise ValueError("lookahead needs the system whose flow it follows: StabilitySurrogate(system, lookahead=...)")
    hidden = tuple(est.hidden)
    if not hidden or any(int(h) != h or h < 1 for h in hidden):
        raise ValueError(f"hidden must be a non-empty tuple of positive widths, got {est.hidden!r}")
    if not (est.lr > 0 and math.isfinite(est.lr)):
        raise ValueError(f"lr must be positive, got {est.lr!r}")
    if not (est.weight_decay >= 0 and math.isfinite(est.weight_decay)):
        raise ValueError(f"weight_decay must be >= 0, got {est.weight_decay!r}")


def check_lookahead(lookahead, steps, system) -> None:
    """A model's ``lookahead`` [s] (None or > 0) and ``lookahead_steps`` (>= 1), and a system that has one."""
    if lookahead is None:
        return
    if isinstance(lookahead, bool) or not isinstance(lookahead, (int, float, np.number)) or not (
            math.isfinite(lookahead) and lookahead > 0):
        raise ValueError(f"lookahead must be a duration [s] > 0 or None, got {lookahead!r}")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(f"lookahead_steps must be a positive integer, got {steps!r}")
    if system is not None and not hasattr(system, "lookahead_state"):
        raise ValueError(f"lookahead needs a system with lookahead_state (an ODESystem); {type(system).__name__} "
                         "has none")


def lookahead_of(est) -> tuple[float, int] | None:
    """``est``'s look ahead as ``(duration [s], RK4 steps)``, None without one."""
    return None if est.lookahead is None else (float(est.lookahead), int(est.lookahead_steps))


def as_weights(sample_weight, n: int) -> torch.Tensor | None:
    """``sample_weight`` of ``n`` training points as a float64 tensor (None: none), checked."""
    if sample_weight is None:
        return None
    w_np = np.asarray(sample_weight, dtype=np.float64).reshape(-1) if not isinstance(
        sample_weight, torch.Tensor) else sample_weight.detach().double().cpu().numpy().reshape(-1)
    if w_np.shape != (n,):
        raise ValueError(f"sample_weight has {w_np.size} entries but there are {n} points")
    if not np.all(np.isfinite(w_np)) or np.any(w_np < 0) or w_np.sum() <= 0:
        raise ValueError("sample_weight must be finite, non-negative and not all zero")
    return torch.from_numpy(w_np)


def check_warm_compatible(est) -> None:
    """Refuse a warm start of ``est`` whose parameters no longer describe its fitted networks or look ahead."""
    ens = est.members_
    n_in = n_network_inputs(est.n_inputs_, len(est.periodic_), int(est.fourier))
    arch = (n_in, tuple(int(h) for h in est.hidden), int(est.n_members), est.activation)
    if lookahead_of(est) != est.lookahead_:
        raise ValueError(f"warm_start needs the fitted lookahead {est.lookahead_}, but the parameters now say "
                         f"{lookahead_of(est)}")
    if arch != (ens.n_in, ens.hidden, ens.n_members, ens.activation):
        raise ValueError(
            f"warm_start needs the fitted architecture (inputs, hidden, n_members, activation) = "
            f"{(ens.n_in, ens.hidden, ens.n_members, ens.activation)}, but the parameters now say {arch}"
        )
