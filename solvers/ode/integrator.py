"""The batched integrator: forward or reverse time, stages, events, per-sample status.

Reverse time is handled once, here at the entry: the loop integrates ``tau = d * t`` forward
with the wrapped field ``dx/dtau = d * f(d * tau, x)``, ``d = +-1``.  Every sample has its own
time, step size, stage and status; samples that stop (final time, event, escape, non-finite
state, step limit) leave the working batch at once, so the cost follows the samples still
running.  Steps are clipped to land exactly on every switching instant and on the final time.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from .events import Event
from .controller import StepController, error_norm, initial_step
from .tableaux import METHODS, Tableau, rk_step
from .status import Status
from .step_rules import RUN, control, landing, point_status, step_status
from .system import DTYPE, ODESystem

__all__ = ["Solution", "integrate"]

#: Weight of the previous step's error in the adaptive methods' step control (0: integral control).
#: Hairer & Wanner's DOPRI5 uses 0.04: on the seed case's forward labels that takes 5 % fewer
#: attempted steps (78.9 against 82.9 per label, rejections 8.3 against 15.6, same labels), but the
#: 1e-10 reverse-time runs take about 5 % longer, so over a training run it is even; and a
#: training run's labels then differ at round-off level, which moved the main job's band test
#: accuracy by half a point (97.15 % against 97.75 %).  Integral control stays the default.
PI_BETA = 0.0


@dataclass
class Solution:
    """Result of :func:`integrate`, one row per sample.

    Attributes
    ----------
    t : torch.Tensor, shape (batch,)
        Time at which each sample stopped [s].
    z : torch.Tensor, shape (batch, dim)
        State there, in analysis coordinates.
    status : torch.Tensor, shape (batch,), int8
        :class:`Status` code per sample.
    event : torch.Tensor, shape (batch,), int64
        Index of the event that stopped the sample, -1 if none.
    stage : torch.Tensor, shape (batch,), int64
        Stage the sample was in when it stopped.
    t_eval : torch.Tensor or None, shape (m,)
        Requested output times [s].
    z_eval : torch.Tensor or None, shape (batch, m, dim)
        States at ``t_eval`` (cubic Hermite dense output); NaN where the sample had stopped.
    n_steps, n_rejected, n_rhs : torch.Tensor, shape (batch,), int64
        Accepted steps, rejected steps and right-hand-side evaluations per sample.
    method, rtol, atol, dt : settings that produced it.
    """

    t: torch.Tensor
    z: torch.Tensor
    status: torch.Tensor
    event: torch.Tensor
    stage: torch.Tensor
    t_eval: torch.Tensor | None
    z_eval: torch.Tensor | None
    n_steps: torch.Tensor
    n_rejected: torch.Tensor
    n_rhs: torch.Tensor
    method: str
    rtol: float | None
    atol: float | None
    dt: float | None

    def count(self) -> dict[str, int]:
        """Number of samples per status name."""
        codes, counts = torch.unique(self.status, return_counts=True)
        return {Status(int(c)).name: int(n) for c, n in zip(codes, counts)}


#: Stopped rows are compacted out of the working set once they are at least 1/COMPACT_SHARE of it.
COMPACT_SHARE = 16


def _times(t, batch: int, name: str) -> torch.Tensor:
    tt = torch.as_tensor(t, dtype=DTYPE).reshape(-1)
    if tt.numel() == 1:
        tt = tt.expand(batch).clone()
    if tt.shape != (batch,):
        raise ValueError(f"{name} must be a scalar or have one entry per sample ({batch}), got {tuple(tt.shape)}")
    if not torch.isfinite(tt).all():
        raise ValueError(f"{name} must be finite")
    return tt


def hermite(x0, f0, x1, f1, h, s):
    """Cubic Hermite interpolant at fraction ``s`` of a step of size ``h`` (per sample)."""
    s = s.unsqueeze(1)
    hh = h.unsqueeze(1)
    s2, s3 = s * s, s * s * s
    return (
        (2 * s3 - 3 * s2 + 1) * x0
        + (s3 - 2 * s2 + s) * hh * f0
        + (-2 * s3 + 3 * s2) * x1
        + (s3 - s2) * hh * f1
    )


class _WorkingBatch:
    """The per-sample arrays of the samples still running, compacted together.

    ``idx`` holds each sample's index in the full batch.  :meth:`keep` drops the samples that
    stopped from every array at once, so the cost of a step follows the samples still running
    and no array can be forgotten.  The states (``STATES``) are ``(batch, dim)``, or, while
    ``rows`` is set, rows ``(dim, batch)``, one per coordinate, as the compiled loop takes them.
    """

    FIELDS = ("idx", "tau", "tau_end", "x", "k1", "h", "stage", "params", "z", "code", "ev", "steps", "accepted", "j",
              "eprev")
    STATES = ("x", "k1", "z")  # (batch, dim), or (dim, batch) rows while ``rows`` is set

    def __init__(self, **arrays) -> None:
        for name in self.FIELDS:
            setattr(self, name, arrays.get(name))
        self.rows = False

    def to_rows(self, rows: bool) -> None:
        """Hold the states as rows ``(dim, batch)`` (True) or as ``(batch, dim)`` (False)."""
        if rows != self.rows:
            for name in self.STATES:
                setattr(self, name, getattr(self, name).t().contiguous())
            self.rows = rows

    def keep(self, samples: torch.Tensor) -> None:
        """Keep only the given samples (a boolean mask or indices)."""
        for name in self.FIELDS:
            a = getattr(self, name)
            if a is not None:
                setattr(self, name, a[:, samples] if self.rows and name in self.STATES else a[samples])

    def __len__(self) -> int:
        return self.idx.numel()


class _Stages:
    """Switch bookkeeping: each sample's stage, its next switching instant, crossing it.

    Times are taus (``d * t``); ``S_pad[:, k] = s_{k-1}`` with ``-inf`` and ``+inf`` padding, so
    the next switch of a sample in stage ``k`` is a gather in either direction.
    """

    def __init__(self, system: ODESystem, switch_times, t0: torch.Tensor, d: float) -> None:
        B = t0.shape[0]
        K = int(system.n_stages)
        S = torch.as_tensor(system.switch_times if switch_times is None else switch_times, dtype=DTYPE)
        if S.ndim == 1:
            S = S.reshape(1, -1).expand(B, -1)
        if S.shape != (B, K - 1):
            raise ValueError(f"switch_times must have shape ({B}, {K - 1}) or ({K - 1},), got {tuple(S.shape)}")
        if K > 1 and not bool((S[:, 1:] >= S[:, :-1]).all()):
            raise ValueError("switch_times must be non-decreasing")
        inf = torch.full((B, 1), float("inf"), dtype=DTYPE)
        self.system, self.d, self.K = system, d, K
        self.S_pad = torch.cat([-inf, S, inf], dim=1)
        self.initial = (S <= t0.unsqueeze(1)).sum(1) if d > 0 else (S < t0.unsqueeze(1)).sum(1)

    def bound(self, batch: _WorkingBatch) -> tuple[torch.Tensor | None, torch.Tensor]:
        """``(next switch, where the step must stop)`` per row, as taus (None: no switches)."""
        if self.K == 1:
            return None, batch.tau_end
        Sp = self.S_pad[batch.idx]
        if self.d > 0:
            nxt = Sp.gather(1, (batch.stage + 1).unsqueeze(1)).squeeze(1)
        else:
            nxt = -Sp.gather(1, batch.stage.unsqueeze(1)).squeeze(1)
        return nxt, torch.minimum(batch.tau_end, nxt)

    def cross(self, batch: _WorkingBatch, switched: torch.Tensor, F, n_rhs: torch.Tensor) -> None:
        """Move the ``switched`` rows into their next stage through the system's jump map.

        A run that ends exactly on a switch reports the state after it, in the new stage, so
        that a run started there continues it.
        """
        if not bool(switched.any()):
            return
        x, tau, stage = batch.x, batch.tau, batch.stage
        new_stage = stage + switched.long() * int(self.d)
        p = None if batch.params is None else batch.params[switched]
        x[switched] = self.system.jump_with_parameters(x[switched], tau[switched] * self.d, stage[switched],
                                                       new_stage[switched], p)
        batch.stage = new_stage
        batch.k1[switched] = F(tau[switched], x[switched], new_stage[switched], p)
        n_rhs[batch.idx[switched]] += 1


class _DenseOutput:
    """States at the requested output times ``t_eval``, by cubic Hermite interpolation of each step.

    ``batch.j`` is each row's next output index; outputs before a sample's own start, or after
    it stopped, stay NaN.
    """

    def __init__(self, t_eval, d: float, t0: torch.Tensor, t1: torch.Tensor, dim: int, rows=None) -> None:
        te_t = torch.as_tensor(np.asarray(t_eval, dtype=np.float64)).reshape(-1)
        tau_e = d * te_t
        if te_t.numel() == 0 or not bool((tau_e[1:] >= tau_e[:-1]).all()):
            raise ValueError("t_eval must be non-empty and monotone in the direction of integration")
        lo, hi = (d * t0).min(), (d * t1).max()
        if bool(tau_e[0] < lo - 1e-12) or bool(tau_e[-1] > hi + 1e-12):
            raise ValueError("t_eval must lie inside [t0, t1]")
        self.te, self.d = tau_e, d
        self.M = tau_e.numel()
        self.rows = None if rows is None else torch.as_tensor(np.asarray(rows, dtype=bool).reshape(-1))
        if self.rows is not None and self.rows.shape != t0.shape:
            raise ValueError(f"t_eval_rows must have one entry per sample ({t0.shape[0]}), got {tuple(self.rows.shape)}")
        self.z = torch.full((t0.shape[0], self.M, dim), float("nan"), dtype=DTYPE)

    def start(self, batch: _WorkingBatch, z0: torch.Tensor) -> None:
        """Output times at a sample's start get its initial point; set ``batch.j`` (rows that record nothing
        have done their outputs)."""
        te, M, tau, idx = self.te, self.M, batch.tau, batch.idx
        eps_t = 1e-15 * tau.abs().clamp_min(1.0)
        j = (te.unsqueeze(0) < (tau - eps_t).unsqueeze(1)).sum(1)
        if self.rows is not None:
            j = torch.where(self.rows[idx], j, M)
        while True:
            m = (j < M) & (te[j.clamp_max(M - 1)] <= tau + eps_t)
            if not bool(m.any()):
                break
            self.z[idx[m], j[m]] = z0[m]
            j[m] += 1
        batch.j = j

    def record(self, batch: _WorkingBatch, accept, tau_new, h_try, x_new, f_new, to_z) -> None:
        """Fill the output times inside the accepted steps from ``batch.tau`` to ``tau_new``, all of them at once
        (each row's outputs ``j .. j + c - 1``, flattened)."""
        te, j = self.te, batch.j
        c = torch.where(accept, (torch.searchsorted(te, tau_new, right=True) - j).clamp_min(0), 0)
        n = int(c.sum())
        if n == 0:
            return
        rows = torch.repeat_interleave(torch.arange(len(c)), c)
        jj = torch.repeat_interleave(j, c) + torch.arange(n) - torch.repeat_interleave(torch.cumsum(c, 0) - c, c)
        s = ((te[jj] - batch.tau[rows]) / h_try[rows]).clamp(0.0, 1.0)
        xi = hermite(batch.x[rows], batch.k1[rows], x_new[rows], f_new[rows], h_try[rows], s)
        zi = to_z(xi, te[jj] * self.d, batch.stage[rows])
        self.z[batch.idx[rows], jj] = zi if batch.params is None else torch.cat([zi, batch.params[rows]], 1)
        batch.j = j + c


def integrate(
    system: ODESystem,
    z0,
    t0,
    t1,
    *,
    method: str = "dopri5",
    rtol: float | None = None,
    atol: float | None = None,
    dt: float | None = None,
    h_max: float | None = None,
    max_steps: int = 100_000,
    t_eval: Sequence[float] | None = None,
    t_eval_rows=None,
    events: Sequence[Event] = (),
    escape: bool = True,
    switch_times=None,
) -> Solution:
    """Integrate a batch of initial points from ``t0`` to ``t1`` (``t1 < t0``: reverse time).

    Parameters
    ----------
    system : ODESystem
        The dynamics.
    z0 : array_like or torch.Tensor, shape (batch, dim) or (dim,)
        Initial points in analysis coordinates; a system's parameter columns last
        (:attr:`~solvers.ode.system.ODESystem.n_parameters`: passed to its right-hand side and switch
        map, not integrated, and in every output point as they came).
    t0, t1 : float or array_like (batch,)
        Start and final times [s]; per sample allowed, but all samples run in the same direction.
    method : {"dopri5", "tsit5", "dop853", "rk4"}
        Embedded 5(4) pairs with error control, Hairer's 8(5,3) pair (fewer steps at tight
        tolerances; no compiled engine: it steps eagerly), or classical fixed-step RK4.
    rtol, atol : float
        Tolerances on the integration state (required for the adaptive methods).
    dt : float
        Step size [s] for ``rk4`` (required there; the last step of each stage is shortened).
    h_max : float, optional
        Largest step [s] of an adaptive method.
    max_steps : int
        Attempted steps per sample before it stops with ``MAX_STEPS``.
    t_eval : sequence of float, optional
        Output times [s], monotone in the direction of integration, inside ``[t0, t1]``.
    t_eval_rows : array_like of bool, shape (batch,), optional
        The samples whose states at ``t_eval`` are recorded (default all); the others' stay NaN, at
        no cost of interpolation.
    events : sequence of Event
        Terminal per-sample events.
    escape : bool
        Stop samples that leave the system's escape box (status ``ESCAPED``).
    switch_times : array_like, optional
        Per-sample switching instants, shape ``(batch, n_stages - 1)`` or ``(n_stages - 1,)``
        [s]; default ``system.switch_times``.

    Returns
    -------
    Solution
    """
    tab, ctrl = _method(method, rtol, atol, dt, max_steps)

    z0 = system.check_z(z0, "z0")
    B, dim = z0.shape
    coords, params = system.split_parameters(z0)  # parameter columns: passed to rhs and jump, not integrated
    t0 = _times(t0, B, "t0")
    t1 = _times(t1, B, "t1")
    if bool((t1 >= t0).all()):
        d = 1.0
    elif bool((t1 <= t0).all()):
        d = -1.0
    else:
        raise ValueError("all samples must integrate in the same direction (t1 >= t0 for all, or t1 <= t0 for all)")
    stages = _Stages(system, switch_times, t0, d)
    dense = None if t_eval is None else _DenseOutput(t_eval, d, t0, t1, dim, t_eval_rows)

    def F(tau, x, st, p):
        dx = system.rhs_with_parameters(tau * d, x, st, p)
        return dx if d > 0 else -dx

    esc_lo = torch.as_tensor(system.escape_lower, dtype=DTYPE)
    esc_hi = torch.as_tensor(system.escape_upper, dtype=DTYPE)
    check_escape = escape and bool(torch.isfinite(torch.cat([esc_lo, esc_hi])).any())

    def check(tau, x, st, idx, p):
        """Status codes from escape, events and non-finite states at the current points; and z (with the
        parameter columns ``p``, as events see a point)."""
        t = tau * d
        z = system.to_z(x, t, st)
        if p is not None:
            z = torch.cat([z, p], 1)
        escaped = ((z < esc_lo) | (z > esc_hi)).any(1) if check_escape else None
        code, ev = point_status(escaped, [e.check(t, z, st, idx) for e in events], torch.isfinite(z).all(1))
        return code, ev, z

    out = _Outputs(B, dim)

    w = _initial_batch(system, z0, coords, params, t0, t1, d, stages, F, check, tab, ctrl, h_max, dt, out.n_rhs)
    if dense is not None:
        dense.start(w, z0)
    h_cap = float("inf") if h_max is None else float(h_max)
    kernel = system.rk_kernel(tab) if tab.adaptive and params is None else None
    eager = _EagerStep(tab, ctrl, kernel, F, d, stages, dense, system, check, h_cap, int(max_steps), out.n_rhs)
    # the compiled engine's whole loop body (step, control, checks, status) on rows, where every
    # piece has a form there; the working set's states are then kept as rows (dim, batch)
    loop = None
    if tab.adaptive and dense is None and stages.K == 1 and params is None and all(e.rows is not None for e in events):
        loop = system.rk_loop(tab)
    if loop is not None:
        w.to_rows(True)
        settings = dict(d=d, ctrl=ctrl, h_cap=h_cap, max_steps=int(max_steps), events=[e.rows for e in events],
                        escape=(esc_lo, esc_hi) if check_escape else None)
    # right-hand sides per attempted step (an FSAL pair's last stage is the next step's first,
    # other methods evaluate f at the new point): the counters are per row, written out as rows stop
    rhs_per_step = tab.stages - 1 if tab.fsal else tab.stages + 1

    while True:
        done = w.code != RUN
        n_done, frozen = int(done.sum()), None
        # stopped rows leave the working set once they are a share of it; until then they stay,
        # frozen (no step of theirs is accepted, their status kept), which spares a compaction
        # of every array at nearly every step
        if n_done * COMPACT_SHARE >= len(w):
            out.retire(w, done, d, rhs_per_step)
            if len(w) == 0:
                break
        elif n_done:
            frozen = done

        if loop is not None:
            got = loop(w.tau, w.x, w.k1, w.h, w.eprev, w.code, w.ev, w.stage, w.tau_end, w.steps, w.accepted,
                       **settings)
            if got is not None:
                w.tau, w.x, w.k1, w.h, w.eprev, w.code, w.ev, w.z, w.steps, w.accepted = got
                continue
            loop = None  # compilation failed: the eager loop from here on
            w.to_rows(False)
        eager(w, frozen)

    return Solution(
        t=out.t, z=out.z, status=out.status, event=out.event, stage=out.stage,
        t_eval=None if dense is None else dense.te * d,
        z_eval=None if dense is None else dense.z,
        n_steps=out.n_steps, n_rejected=out.n_rej, n_rhs=out.n_rhs,
        method=method, rtol=rtol, atol=atol, dt=dt,
    )


def _method(method: str, rtol, atol, dt, max_steps) -> tuple[Tableau, StepController | None]:
    """The tableau of ``method`` and its step controller (None for fixed steps), the settings checked."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {sorted(METHODS)}, got {method!r}")
    tab: Tableau = METHODS[method]
    if tab.adaptive:
        if rtol is None or atol is None:
            raise ValueError(f"{method} needs explicit rtol and atol")
        ctrl = StepController(rtol=float(rtol), atol=float(atol), order=tab.order, beta=PI_BETA)
    else:
        if dt is None or not (dt > 0):
            raise ValueError(f"{method} needs a positive step dt [s], got {dt!r}")
        ctrl = None  # fixed steps: no step control
    if int(max_steps) < 1:
        raise ValueError(f"max_steps must be positive, got {max_steps!r}")
    return tab, ctrl


def _initial_batch(system, z0, coords, params, t0, t1, d, stages, F, check, tab, ctrl, h_max, dt,
                   n_rhs) -> _WorkingBatch:
    """The working set at the start: states, first slopes, statuses (a sample may stop at once) and
    first step sizes; ``n_rhs`` counts the right-hand sides this takes.  ``coords`` and ``params``: the
    points ``z0`` split by :meth:`~solvers.ode.system.ODESystem.split_parameters`."""
    B = z0.shape[0]
    tau = d * t0
    stage = stages.initial.clone()
    x = system.to_state(coords, t0, stage)
    k1 = F(tau, x, stage, params)
    n_rhs += 1
    w = _WorkingBatch(idx=torch.arange(B), tau=tau, tau_end=d * t1, x=x, k1=k1, stage=stage, params=params,
                      z=z0.clone(), steps=torch.zeros(B, dtype=torch.long), accepted=torch.zeros(B, dtype=torch.long))
    code, ev, _ = check(tau, x, stage, w.idx, params)
    code[~torch.isfinite(k1).all(1) & (code == RUN)] = int(Status.NONFINITE)
    code[(tau >= w.tau_end) & (code == RUN)] = int(Status.FINISHED)
    w.code, w.ev = code, ev
    if tab.adaptive:
        hm = (w.tau_end - tau).abs().clamp_min(1e-300)
        if h_max is not None:
            hm = hm.clamp_max(float(h_max))
        w.h = initial_step(lambda tt, xx: F(tt, xx, stage, params), tau, x, k1, tab.order, ctrl.rtol, ctrl.atol, hm)
        n_rhs += 1
    else:
        w.h = torch.full((B,), float(dt), dtype=DTYPE)
    return w


class _Outputs:
    """The full batch's results, written as rows stop and leave the working set."""

    def __init__(self, B: int, dim: int) -> None:
        self.t = torch.empty(B, dtype=DTYPE)
        self.z = torch.empty((B, dim), dtype=DTYPE)
        self.status = torch.full((B,), RUN, dtype=torch.int8)
        self.event = torch.full((B,), -1, dtype=torch.long)
        self.stage = torch.empty(B, dtype=torch.long)
        self.n_steps = torch.zeros(B, dtype=torch.long)
        self.n_rej = torch.zeros(B, dtype=torch.long)
        self.n_rhs = torch.zeros(B, dtype=torch.long)

    def retire(self, w: _WorkingBatch, done: torch.Tensor, d: float, rhs_per_step: int) -> None:
        """Write the ``done`` rows of ``w`` out and drop them from it."""
        sel, keep = done.nonzero().squeeze(1), (~done).nonzero().squeeze(1)
        rows = w.idx[sel]
        self.t[rows] = w.tau[sel] * d
        self.z[rows] = w.z[:, sel].t() if w.rows else w.z[sel]
        self.status[rows] = w.code[sel]
        self.event[rows] = w.ev[sel]
        self.stage[rows] = w.stage[sel]
        self.n_steps[rows] = w.accepted[sel]
        self.n_rej[rows] = w.steps[sel] - w.accepted[sel]
        self.n_rhs[rows] += w.steps[sel] * rhs_per_step
        w.keep(keep)


@dataclass
class _EagerStep:
    """One step of the eager engine for the whole working set: landing on switches and the final
    time, the Runge-Kutta step (a system's fused kernel where it has one), step control, dense
    output, stage crossings and the statuses."""

    tab: Tableau
    ctrl: StepController | None
    kernel: object
    F: Callable
    d: float
    stages: _Stages
    dense: _DenseOutput | None
    system: ODESystem
    check: Callable
    h_cap: float
    max_steps: int
    n_rhs: torch.Tensor

    def __call__(self, w: _WorkingBatch, frozen: torch.Tensor | None) -> None:
        tab, ctrl, F = self.tab, self.ctrl, self.F
        nxt, bound = self.stages.bound(w)
        lands, h_try = landing(w.h, w.tau, bound)
        stage = w.stage
        fused = None if self.kernel is None else self.kernel(w.tau, w.x, h_try, w.k1, self.d, ctrl.rtol, ctrl.atol)
        if fused is not None:
            x_new, en, f_new = fused
        else:
            p = w.params
            x_new, err, f_new = rk_step(tab, lambda tt, xx: F(tt, xx, stage, p), w.tau, w.x, h_try, w.k1)
            if tab.adaptive:
                en = error_norm(err, w.x, x_new, ctrl.rtol, ctrl.atol)
        if tab.adaptive:
            accept, h_next, w.eprev, nonfinite = control(ctrl, w.h, h_try, lands, en, w.eprev, self.h_cap)
        else:
            finite = torch.isfinite(x_new).all(1)
            accept = finite
            h_next = w.h
            nonfinite = ~finite
        if frozen is not None:
            accept = accept & ~frozen

        tau_new = torch.where(lands, bound, w.tau + h_try)
        if f_new is None:
            f_new = F(tau_new, x_new, stage, w.params)
        if self.dense is not None:
            self.dense.record(w, accept, tau_new, h_try, x_new, f_new, self.system.to_z)

        a2 = accept.unsqueeze(1)
        w.x = torch.where(a2, x_new, w.x)
        w.k1 = torch.where(a2, f_new, w.k1)
        w.tau = torch.where(accept, tau_new, w.tau)
        w.steps += 1 if frozen is None else (~frozen).long()
        w.accepted += accept.long()

        reached_end = accept & lands & (bound >= w.tau_end)
        if nxt is not None:
            self.stages.cross(w, accept & lands & (nxt <= bound), F, self.n_rhs)

        # status: events / escape first, then the final time.  A rejected row still holds its
        # last accepted point, which was checked already and gives the same answer again, so all
        # rows are checked at once; frozen rows keep the status they stopped with.
        code, ev, w.z = self.check(w.tau, w.x, w.stage, w.idx, w.params)
        w.code, w.ev = step_status(code, ev, frozen, w.code, w.ev, reached_end, h_next, w.tau, nonfinite, w.steps,
                                   self.max_steps, tab.adaptive)
        w.h = h_next
