"""A plain single-trajectory model of the plant, written straight from docs/model.md.

This is the independent reference that the batched engine is checked against, and the
right-hand side a user would otherwise hand to ``scipy.integrate.solve_ivp``: numpy complex
arithmetic, the integration state ``(theta, zeta)`` of docs/model.md, and a Newton solve of the
algebraic loop ``u = kp vq(w(u)) + zeta`` inside every evaluation.  It shares no code with
:mod:`solvers.plant.model` beyond the case data.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.integrate import solve_ivp

from .case import PlantCase

__all__ = ["ReferencePlant", "reference_run", "reference_trajectory"]


class ReferencePlant:
    """Single-trajectory plant in ``y = [theta_1..theta_n, zeta_1..zeta_n]``.

    Parameters
    ----------
    case : PlantCase
    stages : sequence of solvers.plant.model.Stage, optional
        The same stage data a :class:`~solvers.plant.model.PlantSystem` takes (default: one steady stage).
    """

    def __init__(self, case: PlantCase, stages: Sequence | None = None) -> None:
        self.case = case
        self.n = case.n
        self.w0 = case.w0
        self.kp = np.array([c.kp for c in case.converters])
        self.ki = np.array([c.ki for c in case.converters])
        self.wmax = np.array([c.wmax for c in case.converters])
        if stages is None:
            net = case.network
            self.stages = [(net, np.array([c.id + 1j * c.iq for c in case.converters]), np.zeros(self.n, complex), math.inf)]
        else:
            self.stages = [(s.network, s.id + 1j * s.iq, s.did + 1j * s.diq, s.duration) for s in stages]
        self.starts = np.concatenate([[0.0], np.cumsum([s[3] for s in self.stages[:-1]])])

    def inputs(self, t: float, stage: int):
        net, I0, dI, _ = self.stages[stage]
        return net, I0 + dI * (t - self.starts[stage]), dI

    def vq(self, theta, w, t: float, stage: int) -> np.ndarray:
        """vq_k = Im(v_k e^{-j theta_k}) with v = E + sum_j [R + L (d/dt + j w0)] i_j [V]."""
        net, I, dI = self.inputs(t, stage)
        p = np.exp(1j * theta)
        i = I * p
        di = (dI + 1j * w * I) * p
        v = net.E + (net.R + 1j * self.w0 * net.L) @ i + net.L @ di
        return np.imag(v * np.conj(p))

    def solve_u(self, theta, zeta, t: float, stage: int, u0=None) -> np.ndarray:
        """Newton on u - kp vq(wmax tanh(u / wmax)) - zeta = 0, to machine precision."""
        net, I, _ = self.inputs(t, stage)
        p = np.exp(1j * theta)
        B = net.L * np.real(np.outer(np.conj(p), I * p))  # B_kj = L_kj Re(I_j e^{j(th_j - th_k)})
        u = np.array(zeta if u0 is None else u0, dtype=float)
        for _ in range(50):
            w = self.wmax * np.tanh(u / self.wmax)
            g = u - self.kp * self.vq(theta, w, t, stage) - zeta
            J = np.eye(self.n) - self.kp[:, None] * B * (1 - (w / self.wmax) ** 2)[None, :]
            du = np.linalg.solve(J, g)
            u = u - du
            if np.max(np.abs(du)) <= 1e-15 * max(1.0, np.max(np.abs(u))):
                break
        return u

    def rhs(self, t: float, y: np.ndarray, stage: int) -> np.ndarray:
        n = self.n
        theta, zeta = y[:n], y[n:]
        u = self.solve_u(theta, zeta, t, stage)
        w = self.wmax * np.tanh(u / self.wmax)
        return np.concatenate([w, self.ki * self.vq(theta, w, t, stage)])

    def from_z(self, z, t: float, stage: int) -> np.ndarray:
        z = np.asarray(z, dtype=float)
        theta, w = z[0::2], z[1::2]
        u = self.wmax * np.arctanh(w / self.wmax)
        return np.concatenate([theta, u - self.kp * self.vq(theta, w, t, stage)])

    def to_z(self, y, t: float, stage: int) -> np.ndarray:
        n = self.n
        u = self.solve_u(y[:n], y[n:], t, stage)
        z = np.empty(2 * n)
        z[0::2] = y[:n]
        z[1::2] = self.wmax * np.tanh(u / self.wmax)
        return z


def reference_run(ref: ReferencePlant, y0, t0: float, t1: float, *, method: str = "DOP853", rtol: float = 1e-12,
                  atol: float = 1e-12) -> tuple[np.ndarray, int]:
    """The integration state ``y = [theta, zeta]`` at ``t1`` from ``y0`` at ``t0`` (either direction).

    Stage by stage with solve_ivp; ``y`` is carried unchanged across each switching instant, which
    is the model's rule that theta and zeta are continuous there (docs/model.md).

    Returns
    -------
    y : ndarray, shape (2n,)
    stage : int
        The stage the run ended in (at a switching instant: the one it ran in up to it).
    """
    d = 1.0 if t1 >= t0 else -1.0
    K = len(ref.stages)
    switches = list(ref.starts[1:])

    def stage_at(t):
        return int(sum(1 for s in switches if (s <= t if d > 0 else s < t)))

    k = stage_at(t0)
    y = np.array(y0, dtype=float)
    t = t0
    while True:
        if d > 0:
            t_next = min(t1, switches[k]) if k < K - 1 else t1
        else:
            t_next = max(t1, switches[k - 1]) if k > 0 else t1
        if t_next != t:
            sol = solve_ivp(lambda tt, yy: ref.rhs(tt, yy, k), (t, t_next), y, method=method, rtol=rtol, atol=atol)
            if sol.status != 0:
                raise RuntimeError(f"reference integration failed: {sol.message}")
            y = sol.y[:, -1]
        t = t_next
        if t == t1:
            return y, k
        k += 1 if d > 0 else -1


def reference_trajectory(ref: ReferencePlant, z0, t0: float, t1: float, *, method: str = "DOP853",
                         rtol: float = 1e-12, atol: float = 1e-12) -> np.ndarray:
    """z at ``t1`` from ``z0`` at ``t0`` (either direction), stage by stage with solve_ivp.

    ``theta`` and ``zeta`` are carried continuously across each switching instant
    (:func:`reference_run`).
    """
    switches = list(ref.starts[1:])
    k0 = int(sum(1 for s in switches if (s <= t0 if t1 >= t0 else s < t0)))
    y, k1 = reference_run(ref, ref.from_z(z0, t0, k0), t0, t1, method=method, rtol=rtol, atol=atol)
    return ref.to_z(y, t1, k1)
