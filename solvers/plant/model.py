"""n grid-following converters with saturated PLLs on a multi-port network (docs/model.md).

Analysis coordinates (public): ``z = [theta_1, w_1, theta_2, w_2, ...]`` [rad, rad/s].

Integration state (private): ``x = [theta_1..theta_n, u_1..u_n]`` with ``u_k`` the unsaturated PI
output, ``w_k = wmax_k tanh(u_k / wmax_k)``.  docs/model.md writes the PLL with the integrator state
``zeta_k = u_k - kp_k vq_k``; inside a stage ``(theta, u)`` and ``(theta, zeta)`` are the same
state in other coordinates, and differentiating ``u = kp vq + zeta`` exactly (the ``tanh'``
factor kept, unlike the paper's mass term) turns the algebraic loop ``u = kp (a + B w(u)) + zeta``
into one small *linear* solve per right-hand side::

    (I - kp B S) du/dt = kp D + ki vq,      S = diag(1 - (w / wmax)^2)

where ``vq = a + B w`` and ``D`` is the time derivative of ``vq`` at frozen ``w``.  At a switching
instant ``zeta`` is continuous (docs/model.md), so :meth:`PlantSystem.jump` maps ``u`` across the
switch by solving the algebraic loop once with the new inputs.  ``to_z`` and ``to_state`` are
closed-form.  The equations themselves, on per-sample columns, are
:class:`~solvers.plant.equations.PlantEquations`, which the plant holds with its stages' inputs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from .case import Network, PlantCase
from ..region.ellipsoid import quadratic_rows
from .engines import resolve_engine, select_rhs
from .equations import PlantEquations, stage_inputs, stage_rows
from ..ode.events import Event
from ..ode.status import Outcome
from ..ode.system import DTYPE, ODESystem, as_batch, hurwitz_eigenvalues, period_shift

__all__ = ["Stage", "PlantSystem", "EquilibriumError"]


class EquilibriumError(ValueError):
    """No usable equilibrium: Newton failed, the Jacobian is singular, or it is not Hurwitz."""


@dataclass(frozen=True)
class Stage:
    """Inputs of one stage: a network and affine-in-time current references.

    Attributes
    ----------
    network : Network
    id, iq : ndarray, shape (n,)
        Current references at the start of the stage [A peak].
    did, diq : ndarray, shape (n,)
        Their rates of change during the stage [A/s].
    duration : float
        Length of the stage [s]; ``inf`` for the last one.
    """

    network: Network
    id: np.ndarray
    iq: np.ndarray
    did: np.ndarray
    diq: np.ndarray
    duration: float = math.inf

    def to_dict(self) -> dict:
        return {
            "network": self.network.to_dict(),
            "id": np.asarray(self.id).tolist(),
            "iq": np.asarray(self.iq).tolist(),
            "did": np.asarray(self.did).tolist(),
            "diq": np.asarray(self.diq).tolist(),
            "duration": None if math.isinf(self.duration) else float(self.duration),
        }


_TWO_PI = 2 * math.pi


def _unreachable_rows(t, z, stage, th0, r, wmax, T):
    """The *unreachable* label event on rows: ``|theta_k - theta_k0| - r_k > wmax_k (T - t)`` for some k."""
    out = None
    for k in range(len(z) // 2):
        far = ((z[2 * k] - th0[k]).abs() - r[k]) > wmax[k] * (T - t)
        out = far if out is None else out | far
    return out


def _slipped_rows(t, z, stage, th0, P, center, level, last):
    """The *pole slip* label event on rows: inside the ellipsoid shifted by ``2 pi m``, ``m != 0``."""
    dz, moved = [], None
    for i, zi in enumerate(z):
        if i % 2 == 0:
            shift = period_shift(zi - th0[i // 2], _TWO_PI)
            zi = zi - shift
            moved = (shift != 0) if moved is None else moved | (shift != 0)
        dz.append(zi - center[i])
    return moved & (quadratic_rows(dz, P) <= level) & (stage == last)


class PlantSystem(ODESystem):
    """The converter plant as an :class:`ODESystem` (docs/model.md), possibly staged.

    Parameters
    ----------
    case : PlantCase
        Converters, network, analysis settings.
    stages : sequence of Stage, optional
        Time-varying inputs; stage ``k`` starts at the sum of the previous durations (t = 0 is
        the start of stage 0) and the last stage must have constant inputs and infinite
        duration.  Default: one stage with the case's network and operating currents.
    engine : {"fused", "elementwise", "compiled"}, optional
        How the right-hand side and the integrator's loop run (:mod:`solvers.plant.engines`; the same
        labels, not the same speed).  Default: the environment variable ``WPP_ROA_RHS`` as the plant
        is built, else ``"fused"``; :attr:`engine` holds the name.  Not part of the fingerprint.
    """

    #: A plant's labels need no orbit watch: its own events prove pole slips exactly, and its
    #: compiled loop takes only events with a rows form.
    watch_orbits = False
    #: Which system of which case (:func:`solvers.system_from_recipe`); None for stages made by hand.
    recipe: dict | None = None

    def __init__(self, case: PlantCase, stages: Sequence[Stage] | None = None, *, engine: str | None = None) -> None:
        self.engine = resolve_engine(engine)  # the default read now, once: the plant keeps it
        self.case = case
        n = case.n
        self.n = n
        self.w0 = case.w0
        self.kp = [c.kp for c in case.converters]
        self.ki = [c.ki for c in case.converters]
        self.wmax = [c.wmax for c in case.converters]
        self._wmax_t = torch.tensor(self.wmax, dtype=DTYPE)
        if stages is None:
            stages = [
                Stage(case.network, np.array([c.id for c in case.converters]),
                      np.array([c.iq for c in case.converters]), np.zeros(n), np.zeros(n))
            ]
            self.recipe = {"system": "pre-fault", "case": case.to_dict()}
        stages = tuple(stages)
        self._check_stages(stages)
        self.stages = stages
        self.n_stages = len(stages)
        starts = np.concatenate([[0.0], np.cumsum([s.duration for s in stages[:-1]])])
        self.switch_times = tuple(float(v) for v in starts[1:])
        #: The equations with each stage's inputs (stage k: column k).
        self.equations = PlantEquations(n, self.w0, self.wmax,
                                        [stage_inputs(s, st, self.kp, self.ki) for s, st in zip(stages, starts)],
                                        per_row=self.n_stages > 1)
        theta0 = self._solve_equilibrium()
        z0 = np.zeros(2 * n)
        z0[0::2] = theta0
        hw = case.theta_halfwidth
        wf = case.w_fraction
        lower = np.zeros(2 * n)
        upper = np.zeros(2 * n)
        lower[0::2], upper[0::2] = theta0 - hw, theta0 + hw
        lower[1::2] = [-wf * w for w in self.wmax]
        upper[1::2] = [wf * w for w in self.wmax]
        # Angles have no escape bound: a wound-up PLL (w near wmax, large u) can travel many
        # poles and still come back within the horizon; label_events gives the exact early exits.
        esc_lo, esc_hi = np.full(2 * n, -np.inf), np.full(2 * n, np.inf)
        if n == 2:
            names = ("x1", "x2", "y1", "y2")
        else:
            names = tuple(f"{p}{k + 1}" for k in range(n) for p in ("theta", "w"))
        units = ("rad", "rad/s") * n
        self.name = case.name
        self.periodic = {2 * k: 2 * math.pi for k in range(n)}  # the PLL angles (labels stay strict by default)
        self._f = None
        self._rhs_fn = None
        self._set_geometry(2 * n, z0, lower, upper, names, units, (esc_lo, esc_hi))
        self._check_hurwitz()

    def __getstate__(self) -> dict:
        # the right-hand side is a cache built on first use: a copy sent to a worker rebuilds it
        return {**self.__dict__, "_rhs_fn": None}

    # ------------------------------------------------------------------ set-up
    def _check_stages(self, stages) -> None:
        n = self.n
        if not stages:
            raise ValueError("stages must not be empty")
        for k, s in enumerate(stages):
            if s.network.n != n:
                raise ValueError(f"stage {k}: network has {s.network.n} ports, the case has {n} converters")
            for nm in ("id", "iq", "did", "diq"):
                if np.asarray(getattr(s, nm)).shape != (n,):
                    raise ValueError(f"stage {k}: {nm} must have {n} entries")
            last = k == len(stages) - 1
            if last and not math.isinf(s.duration):
                raise ValueError("the last stage must have infinite duration")
            if not last and not (0 < s.duration < math.inf):
                raise ValueError(f"stage {k}: duration must be positive and finite, got {s.duration}")
        last = stages[-1]
        if np.any(last.did != 0) or np.any(last.diq != 0):
            raise ValueError("the last stage must have constant currents (did = diq = 0)")

    def rhs(self, t: torch.Tensor, x: torch.Tensor, stage: torch.Tensor) -> torch.Tensor:
        """du/dt and d theta/dt on the integration state, by the plant's ``engine``.

        The default is :class:`~solvers.plant.fused.FusedPlantRHS` (a few large tensor operations, no
        compilation); ``"elementwise"`` is :meth:`rhs_elementwise`, the term-by-term form, and
        ``"compiled"`` the fused form here too, with the integrator's loop body compiled
        (:meth:`rk_loop`, :meth:`rk_kernel`; eager steps, with one warning, where compilation fails).
        """
        return self.engine_rhs(t, x, stage)

    def rk_kernel(self, tab):
        """The compiled step of ``tab`` with the ``compiled`` engine (:mod:`solvers.plant.compiled`), else None."""
        make = getattr(self.engine_rhs, "rk_kernel", None)
        return None if make is None else make(tab)

    def rk_loop(self, tab):
        """The compiled loop body of ``tab`` with the ``compiled`` engine (:meth:`ODESystem.rk_loop`), else None."""
        kernel = self.rk_kernel(tab)
        return None if kernel is None else kernel.loop

    @property
    def engine_rhs(self):
        """The right-hand side callable of :attr:`engine` (:func:`solvers.plant.engines.select_rhs`), built on first use."""
        if self._rhs_fn is None:
            self._rhs_fn = select_rhs(self, self.engine)
        return self._rhs_fn

    def rhs_elementwise(self, t: torch.Tensor, x: torch.Tensor, stage: torch.Tensor) -> torch.Tensor:
        """The right-hand side term by term on per-sample columns (docs/model.md, the reference form:
        :meth:`solvers.plant.equations.PlantEquations.rhs`)."""
        return self.equations.rhs(t, x, stage)

    # ------------------------------------------------------------------ coordinates
    def check_z(self, z, name: str = "z") -> torch.Tensor:
        zz = as_batch(z, self.dim, name)
        over = zz[:, 1::2].abs() >= self._wmax_t
        if bool(over.any()):
            i, k = (int(v) for v in torch.nonzero(over)[0])
            raise ValueError(
                f"{name}[{i}]: |{self.names[2 * k + 1]}| = {abs(zz[i, 2 * k + 1].item()):.6g} rad/s is not below "
                f"wmax = {self.wmax[k]:.6g} rad/s: not a state of the saturated PLL"
            )
        return zz

    def is_state(self, z: torch.Tensor) -> torch.Tensor:
        """Finite rows with every ``|w_k| < wmax_k`` (a ``w`` that rounds to ``wmax`` is not a state)."""
        return torch.isfinite(z).all(dim=1) & (z[:, 1::2].abs() < self._wmax_t).all(dim=1)

    @property
    def state_dim(self) -> int:
        return 2 * self.n

    def to_state(self, z: torch.Tensor, t=None, stage=None) -> torch.Tensor:
        th = z[:, 0::2]
        u = self._wmax_t * torch.atanh(z[:, 1::2] / self._wmax_t)
        return torch.cat([th, u], dim=1)

    def to_z(self, x: torch.Tensor, t=None, stage=None) -> torch.Tensor:
        n = self.n
        w = self._wmax_t * torch.tanh(x[:, n:] / self._wmax_t)
        return torch.stack([x[:, :n], w], dim=2).reshape(x.shape[0], 2 * n)

    def to_z_tangent(self, x: torch.Tensor, dx: torch.Tensor, t=None, stage=None) -> torch.Tensor:
        """:meth:`to_z`'s derivative along ``dx``: ``d theta`` and ``dw = (1 - (w / wmax)^2) du``."""
        n = self.n
        tw = torch.tanh(x[:, n:] / self._wmax_t)
        dw = torch.addcmul(torch.ones((), dtype=DTYPE), tw, tw, value=-1.0) * dx[:, n:]
        return torch.stack([dx[:, :n], dw], dim=2).reshape(x.shape[0], 2 * n)

    def vq(self, z, t=0.0, stage=None) -> torch.Tensor:
        """q-axis voltage seen by each PLL [V peak], shape ``(batch, n)``.

        Parameters
        ----------
        z : array_like, shape (batch, 2n)
            Points in analysis coordinates.
        t : float or array_like, shape (batch,)
            Time [s] (matters only while currents ramp).
        stage : int or array_like of int, shape (batch,), optional
            Stage index (default: the last).
        """
        zz = self.check_z(z)
        tt, st = stage_rows(zz.shape[0], t, stage, self.n_stages)
        cols = self.equations.vq(zz[:, 0::2].T.contiguous(), list(zz[:, 1::2].T.contiguous()), tt, st)
        # a port whose q-voltage does not depend on the state (decoupled, no id) comes back as a float
        return torch.stack([c if isinstance(c, torch.Tensor) else torch.full_like(tt, c) for c in cols], 1)

    def zeta(self, z, t=0.0, stage=None) -> torch.Tensor:
        """The PI integrator states ``zeta_k = u_k - kp_k vq_k`` at points ``z`` [rad/s], ``(batch, n)``.

        Parameters
        ----------
        z : array_like, shape (batch, 2n)
            Points in analysis coordinates.
        t : float or array_like, shape (batch,)
            Time [s] (matters only while currents ramp).
        stage : int or array_like of int, shape (batch,), optional
            Stage index (default: the last).
        """
        zz = self.check_z(z)
        tt, st = stage_rows(zz.shape[0], t, stage, self.n_stages)
        x = self.to_state(zz)
        n = self.n
        cols = x.T.contiguous()
        return torch.stack(self.equations.zeta(cols[:n], list(cols[n:]), tt, st), dim=1)

    def z_from_zeta(self, theta, zeta, t=0.0, stage=None) -> torch.Tensor:
        """The point whose angles are ``theta`` [rad] and PI integrators ``zeta`` [rad/s].

        The PLL frequencies follow from the algebraic loop ``u = kp vq(theta, w(u)) + zeta``,
        ``w = wmax tanh(u / wmax)``: the map a switch needs, where theta and zeta are continuous and
        w jumps with the inputs (docs/model.md).

        Parameters
        ----------
        theta, zeta : array_like, shape (batch, n)
        t : float or array_like, shape (batch,)
            Time [s].
        stage : int or array_like of int, shape (batch,), optional
            Stage index (default: the last).

        Returns
        -------
        torch.Tensor, shape (batch, 2n)
        """
        th = torch.as_tensor(theta, dtype=DTYPE).reshape(-1, self.n)
        ze = torch.as_tensor(zeta, dtype=DTYPE).reshape(-1, self.n)
        if th.shape != ze.shape:
            raise ValueError(f"theta has shape {tuple(th.shape)}, zeta {tuple(ze.shape)}")
        tt, st = stage_rows(th.shape[0], t, stage, self.n_stages)
        thc = th.T.contiguous()
        u = self.equations.u_of_zeta(thc, list(ze.T.contiguous()), tt, st)
        return self.to_z(torch.stack(list(thc) + u, dim=1))

    def jump(self, x: torch.Tensor, t: torch.Tensor, old: torch.Tensor, new: torch.Tensor) -> torch.Tensor:
        """Map the state across a switch: theta and zeta = u - kp vq are continuous."""
        return self.equations.jump(x, t, old, new)

    # ------------------------------------------------------------------ equilibrium
    def _a_of_theta(self, theta: torch.Tensor) -> torch.Tensor:
        th = theta.reshape(self.n, 1)
        eq = self.equations
        p = eq.columns[-1]
        c, s, cy, sy = eq.geometry(th)
        a, _, _, _ = eq.aB(c, s, cy, sy, p, p["Ir"], p["Ii"])
        return torch.stack([ak.reshape(()) if not isinstance(ak, float) else torch.tensor(ak, dtype=DTYPE) for ak in a])

    def _solve_equilibrium(self, tol: float = 1e-10, max_iter: int = 50) -> np.ndarray:
        """Newton on a(theta) = 0 from the paper's eq. 13 guess [rad]."""
        p = self.equations.columns[-1]
        guess = []
        for k in range(self.n):
            E = complex(p["Er"][k], p["Ei"][k])
            if abs(E) == 0:
                raise EquilibriumError(f"port {k + 1} has no open-circuit voltage (E = 0): no synchronous equilibrium")
            arg = (p["R"][k][k] * p["Ii"][k] + self.w0 * p["L"][k][k] * p["Ir"][k]) / abs(E)
            guess.append(math.asin(max(-1.0, min(1.0, arg))) + math.atan2(E.imag, E.real))
        th = torch.tensor(guess, dtype=DTYPE)
        scale = max(abs(complex(p["Er"][k], p["Ei"][k])) for k in range(self.n))
        for it in range(max_iter):
            a = self._a_of_theta(th)
            if float(a.abs().max()) <= tol * scale:
                return th.numpy().copy()
            J = torch.autograd.functional.jacobian(self._a_of_theta, th)
            if not torch.isfinite(J).all() or abs(float(torch.linalg.det(J))) < 1e-12 * scale**self.n:
                raise EquilibriumError(f"singular Jacobian of a(theta) at Newton iterate {it} (theta = {th.tolist()})")
            th = th - torch.linalg.solve(J, a)
        raise EquilibriumError(
            f"Newton for the equilibrium did not converge in {max_iter} iterations "
            f"(|a| = {float(self._a_of_theta(th).abs().max()):.3g} V): the operating point may not exist "
            "(too much current for the grid strength)"
        )

    def _check_hurwitz(self) -> None:
        self.eigenvalues = hurwitz_eigenvalues(self.jacobian(), EquilibriumError)

    def label_events(self, ellipsoid, horizon: float) -> tuple:
        """Two exact early exits for labels (both prove the region is not entered in time).

        * *unreachable*: ``|theta_k - theta_k0| > r_k + wmax_k (T - t)`` for some k, where ``r_k`` is
          the ellipsoid's half-extent in ``theta_k``; since ``|d theta_k/dt| < wmax_k`` the region
          cannot be reached by ``T``.
        * *pole slip*: the point lies in a copy of the ellipsoid shifted by ``2 pi m`` (``m != 0``)
          in the angles.  The dynamics are ``2 pi``-periodic in each angle and the ellipsoid is
          positively invariant, so the trajectory stays in that copy: it settles at
          ``theta0 + 2 pi m`` and never enters the region of ``theta0`` (docs/model.md).
        """
        T = torch.tensor(float(horizon), dtype=DTYPE)
        th0 = torch.as_tensor(self.z0[0::2], dtype=DTYPE)
        Pinv = np.linalg.inv(ellipsoid.P)
        r = torch.as_tensor(np.sqrt(ellipsoid.level * np.diag(Pinv))[0::2], dtype=DTYPE)
        last = self.n_stages - 1

        def slipped(t, z, stage):  # the rows form below, with an early exit while no angle has moved
            shift = period_shift(z[:, 0::2] - th0, _TWO_PI)
            moved = (shift != 0).any(1)
            if not bool(moved.any()):
                return moved
            zs = z.clone()
            zs[:, 0::2] -= shift
            return moved & ellipsoid.contains(zs) & (stage == last)

        return (
            Event("cannot reach the initial region within the horizon",
                  rows=(_unreachable_rows, (th0, r, self._wmax_t, T)), outcome=Outcome.UNREACHABLE),
            Event("settled at another pole (pole slip)", slipped,
                  rows=(_slipped_rows, (th0, *ellipsoid.tensors(), last)), outcome=Outcome.POLE_SLIP),
        )

    def describe(self) -> dict:
        return {
            "kind": "PlantSystem",
            "case": self.case.to_dict(),
            "stages": [s.to_dict() for s in self.stages],
        }
