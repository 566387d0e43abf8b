"""The compiled engine: the integrator's loop on rows, fused by ``torch.compile``.

The eager right-hand side (:class:`~solvers.plant.fused.FusedPlantRHS`) is a chain of tensor operations,
each a pass over memory; a step of an embedded 5(4) pair is six of them plus the stage
combinations and the error norm, some forty passes, and the loop around it (step control, the
accepted states, the events, the status) as many again.  Here the same arithmetic is written on
*rows* (one ``(batch,)`` tensor per state component, every coefficient a Python number), so that
``torch.compile`` fuses it into vectorised loops over the samples in which each sample's numbers
stay in registers.  The layout matters: over ``(batch, dim)`` the compiler vectorises along the
tiny ``dim`` and the loop runs scalar, over ``(dim, batch)`` rows it vectorises along the batch.

* :meth:`CompiledStep.loop`: one pass of :func:`solvers.ode.integrator.integrate`'s loop over the
  working set, under the rules of :mod:`solvers.ode.step_rules`, where every event has a rows form
  (:class:`solvers.ode.events.Event`) and there is no dense output;
* :meth:`CompiledStep.__call__`: the step alone, for the eager loop otherwise.

Only single-stage systems (whose currents are constant) are handled; :meth:`solvers.plant.model.PlantSystem.rk_kernel`
returns None for the others, and :func:`solvers.ode.integrator.integrate` then takes the eager step.
Tolerances, the direction of time and the events' numbers are tensor arguments, so one
compilation serves every call.  Compilation needs a C compiler; any failure makes both return
None from then on (the eager loop takes over) with one warning.
"""

from __future__ import annotations

import dataclasses
import warnings

import torch

from ..ode.controller import StepController
from .fused import FusedPlantRHS, solve_rows
from ..ode.tableaux import Tableau
from ..ode.step_rules import RUN, control, landing, point_status, step_status
from ..ode.system import DTYPE

__all__ = ["RowsPlantRHS", "CompiledStep", "solve_rows"]

_failed: list[str] = []  # once compilation has failed in this process, it is not tried again


def _lin(row: list[float], F: list[torch.Tensor]) -> torch.Tensor | float:
    """``sum_j row[j] F[j] + row[-1]`` over the nonzero coefficients (a Python float if none)."""
    acc = None
    for c, f in zip(row[:-1], F):
        if c != 0.0:
            acc = f * c if acc is None else acc + f * c
    if acc is None:
        return row[-1]
    return acc + row[-1] if row[-1] != 0.0 else acc


class RowsPlantRHS:
    """The fused right-hand side of a single-stage plant, on rows: ``f(t, X) -> list of 2n rows`` (``t`` unused).

    The coefficient tables of :class:`~solvers.plant.fused.FusedPlantRHS` become Python numbers (zero
    entries dropped) and the arithmetic is the same, written per row, the loop solved as there
    (:func:`solvers.plant.fused.solve_rows`).
    """

    def __init__(self, fused: FusedPlantRHS) -> None:
        if fused.K != 1 or fused.ramps:
            raise ValueError("the row form handles single-stage systems (constant currents) only")
        self.n = fused.n
        self.C0, self.CK = ([row + [0.0] for row in C.tolist()] for C in fused.C0T)  # no constant: a zero one
        self.wmax = [float(v) for v in fused.wmax.reshape(-1)]
        self.dominant = fused.dominant

    def to_z(self, X: list[torch.Tensor]) -> list[torch.Tensor]:
        """Analysis coordinates ``[theta_1, w_1, theta_2, w_2, ...]`` of state rows, as :meth:`PlantSystem.to_z`."""
        n, z = self.n, []
        for k, wm in enumerate(self.wmax):
            z += [X[k], wm * torch.tanh(X[n + k] / wm)]
        return z

    def __call__(self, t: torch.Tensor, X: list[torch.Tensor]) -> list[torch.Tensor]:
        n = self.n
        th, u = X[:n], X[n:]
        c = [torch.cos(v) for v in th]
        s = [torch.sin(v) for v in th]
        tw = [torch.tanh(v * (1.0 / wm)) for v, wm in zip(u, self.wmax)]
        w = [a * wm for a, wm in zip(tw, self.wmax)]
        S = [1.0 - a * a for a in tw]
        w2 = [v * v for v in w]
        # the fused form's features [c, s] x [S, 1, w, w^2]
        F = [part[k] * mult[k] for mult in (S, [1.0] * n, w, w2) for part in (c, s) for k in range(n)]
        G = [_lin(row, F[2 * n:]) for row in self.C0]
        U1, V1, Uw, Vw, T = (G[i * n:(i + 1) * n] for i in range(5))
        r = [c[k] * (U1[k] - w[k] * Uw[k]) + s[k] * (V1[k] - w[k] * Vw[k]) + T[k] for k in range(n)]
        GK = [_lin(row, F[: 4 * n]) for row in self.CK]
        M = [[c[k] * GK[k * n + j] + s[k] * GK[n * n + k * n + j] for j in range(n)] for k in range(n)]
        return w + solve_rows(M, r, pivot=not self.dominant)


def _step_rows(rhs: RowsPlantRHS, tab: Tableau):
    """The step ``(tau, X, h, K1, d, rtol, atol) -> (X_new, err_norm, F_new)`` on ``(dim, batch)`` rows."""
    stages, A, C, B_err = tab.stages, tab.a, tab.c, tab.b_err

    def step(tau, X, h, K1, d, rtol, atol):
        x = list(X.unbind(0))
        ks = [list(K1.unbind(0))]
        dim = len(x)
        xi = x
        for i in range(1, stages):
            xi = []
            for q in range(dim):
                inc = None
                for a, k in zip(A[i], ks):
                    if a != 0.0:
                        inc = k[q] * a if inc is None else inc + k[q] * a
                xi.append(x[q] + h * inc)
            f = rhs(d * (tau + C[i] * h), xi)
            ks.append([d * v for v in f])
        x_new = xi  # FSAL: the last stage is taken at the new point
        en = None
        for q in range(dim):
            e = None
            for b, k in zip(B_err, ks):
                if b != 0.0:
                    e = k[q] * b if e is None else e + k[q] * b
            scale = torch.maximum(x[q].abs(), x_new[q].abs()) * rtol + atol
            term = (e * h / scale) ** 2
            en = term if en is None else en + term
        return torch.stack(x_new, 0), torch.sqrt(en * (1.0 / dim)), torch.stack(ks[-1], 0)

    return step


def _loop_body(rhs: RowsPlantRHS, tab: Tableau):
    """One pass of the integrator's loop on rows, as two functions: ``propose`` (where the step
    lands, the step itself) and ``settle`` (control, accepted states, checks, status); single
    stage, no dense output.

    The arrays are the working set's, the states rows ``(dim, batch)``; the rules are those of
    the eager loop (:mod:`solvers.ode.step_rules`), so that the two loops differ only in rounding.
    Two compiled graphs rather than one: in one graph the compiler recomputes the whole step
    wherever the accepted state is needed instead of storing it, which made a pass 2x slower.
    """
    step = _step_rows(rhs, tab)

    def propose(tau, X, h, K1, tau_end, d, rtol, atol):
        lands, h_try = landing(h, tau, tau_end)
        return (lands, h_try, *step(tau, X, h_try, K1, d, rtol, atol))

    def settle(tau, X, K1, h, eprev, code, ev, stage, tau_end, steps, accepted, lands, h_try, X_new, en, F_new,
               d, h_cap, max_steps, ctrl, events, escape):
        frozen = code != RUN
        accept, h_next, eprev, nonfinite = control(ctrl, h, h_try, lands, en, eprev, h_cap)
        accept = accept & ~frozen
        tau = torch.where(accept, torch.where(lands, tau_end, tau + h_try), tau)
        X = torch.where(accept, X_new, X)
        K1 = torch.where(accept, F_new, K1)
        steps = steps + (~frozen).long()
        z = rhs.to_z(list(X.unbind(0)))
        t = tau * d
        escaped = None
        if escape is not None:
            lo, hi = escape
            for i, zi in enumerate(z):
                out = (zi < lo[i]) | (zi > hi[i])
                escaped = out if escaped is None else escaped | out
        finite = torch.isfinite(z[0])
        for zi in z[1:]:
            finite = finite & torch.isfinite(zi)
        new_code, new_ev = point_status(escaped, [fn(t, z, stage, *args) for fn, args in events], finite)
        code, ev = step_status(new_code, new_ev, frozen, code, ev, accept & lands, h_next, tau, nonfinite, steps,
                               max_steps, True)
        return tau, X, K1, h_next, eprev, code, ev, torch.stack(z, 0), steps, accepted + accept.long()

    return propose, settle


class CompiledStep:
    """The compiled loop and step of one tableau for one plant.

    :meth:`loop` is a whole pass of the integrator's loop on rows.  Called as
    ``kernel(tau, x, h, k1, d, rtol, atol)`` it is the step alone: ``x``, ``k1`` are
    ``(batch, dim)`` as in the eager loop; it returns ``(x_new, err_norm, f_new)`` as
    :func:`~solvers.ode.tableaux.rk_step` followed by :func:`~solvers.ode.controller.error_norm`
    would, or None (then the caller takes the eager step) for a single sample and once
    compilation has failed.
    """

    def __init__(self, rhs: RowsPlantRHS, tab: Tableau) -> None:
        if not (tab.adaptive and tab.fsal) or tab.b_err3 is not None:
            raise ValueError(f"the compiled step needs an embedded FSAL pair of one error estimate, got {tab.name}")
        self.tab = tab
        self._fn = torch.compile(_step_rows(rhs, tab), dynamic=True)  # compiles on the first call
        self._propose, self._settle = (torch.compile(f, dynamic=True) for f in _loop_body(rhs, tab))
        self._controllers: dict[tuple, StepController] = {}

    def __call__(self, tau, x, h, k1, d: float, rtol: float, atol: float):
        # a batch of one sample would be compiled anew (the compiler specialises sizes 0 and 1):
        # the last straggler of a batch steps eagerly instead
        if _failed or x.shape[0] < 2:
            return None
        one = torch.ones((), dtype=DTYPE)
        try:
            X, en, F = self._fn(tau, x.t().contiguous(), h, k1.t().contiguous(), one * d, one * rtol, one * atol)
        except Exception as exc:  # inductor needs a C compiler; any failure: the eager step from now on
            _fail(exc)
            return None
        return X.t(), en, F.t()

    def loop(self, tau, X, K1, h, eprev, code, ev, stage, tau_end, steps, accepted, *, d: float,
             ctrl: StepController, h_cap: float, max_steps: int, events: list, escape):
        """One pass of :func:`solvers.ode.integrator.integrate`'s loop over the working set, compiled.

        ``X``, ``K1`` are rows ``(dim, batch)``; ``events`` the events' rows forms ``(fn, args)``;
        ``escape`` the escape box ``(lower, upper)`` or None.  Returns the working set's new
        ``(tau, X, K1, h, eprev, code, ev, Z, steps, accepted)``, ``Z`` rows of analysis
        coordinates, or None once compilation has failed (the caller's eager loop takes over).
        A lone sample is stepped beside a copy of itself (the compiler specialises a batch of one).
        """
        if _failed:
            return None
        one = torch.ones((), dtype=DTYPE)
        # the controller's constants are compiled in; one controller per set of them, whatever the
        # tolerances (which enter as tensors), so that a new call does not compile anew
        rtol, atol = one * ctrl.rtol, one * ctrl.atol
        key = (ctrl.order, ctrl.safety, ctrl.factor_min, ctrl.factor_max, ctrl.beta)
        ctrl = self._controllers.setdefault(key, dataclasses.replace(ctrl, rtol=0.5, atol=0.5))
        per_sample = [tau, X, K1, h, eprev, code, ev, stage, tau_end, steps, accepted]
        lone = tau.shape[0] == 1
        if lone:
            per_sample = [None if a is None else torch.cat([a, a], dim=a.ndim - 1) for a in per_sample]
        tau, X, K1, h, _, _, _, _, tau_end, _, _ = per_sample
        d = one * d
        try:
            proposed = self._propose(tau, X, h, K1, tau_end, d, rtol, atol)
            got = self._settle(*per_sample, *proposed, d, one * h_cap, torch.tensor(max_steps), ctrl, events, escape)
        except Exception as exc:
            _fail(exc)
            return None
        return tuple(None if a is None else a[..., :1] for a in got) if lone else got


def _fail(exc: Exception) -> None:
    """Remember that compilation failed in this process, and say so once."""
    first = str(exc).splitlines()[0] if str(exc) else ""
    _failed.append(first)
    warnings.warn(f"torch.compile of the plant's Runge-Kutta step failed ({type(exc).__name__}: {first}); "
                  "using the eager step", RuntimeWarning, stacklevel=4)
