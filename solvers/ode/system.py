"""Batched dynamical systems in analysis coordinates, with a domain box.

An :class:`ODESystem` is what every algorithm of the project works on: the integrator, the
Lyapunov initial region, reverse-time TLRoA, labels, the surrogate and the slices.  Its public
face speaks *analysis coordinates* ``z`` (``(batch, dim)`` float64); the state it integrates is
private to it, and :meth:`ODESystem.to_state` / :meth:`ODESystem.to_z` are the one place that
converts between the two.  For a user system both are the identity; the converter plant
(:mod:`solvers.plant.model`) integrates ``(theta, zeta)`` while its users see ``(theta, w)``.

Systems may be *staged*: their inputs change at switching instants (a fault, its clearing, the
end of a current ramp).  Stage ``k`` covers ``[s_{k-1}, s_k)`` with ``s_{-1} = -inf`` and
``s_{K-1} = +inf``; the integrator tracks each sample's stage and lands exactly on every switch.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch.autograd import forward_ad

from .box import Box, _vector
from .checks import positive_int, positive_number
from .events import Event
from .status import Outcome
from .lookahead import LookAheadState, advance, begin, total_steps

DTYPE = torch.float64
#: Rows times the square of the state's dimension in one :meth:`ODESystem.lookahead_state` call
#: (:attr:`ODESystem.lookahead_rows`): a step's working set, the rows of its operations, then stays
#: in cache (``benchmarks/lookahead_rows.py``).
LOOKAHEAD_CELLS = 2 ** 18

__all__ = ["ODESystem", "Box", "as_batch", "hurwitz_eigenvalues", "period_vector", "period_shift", "DTYPE"]


def _periods(periodic, dim: int) -> dict[int, float]:
    """``{coordinate: period}`` checked: indices in ``range(dim)``, periods positive and finite."""
    if periodic is None:
        return {}
    try:
        items = dict(periodic).items()
    except (TypeError, ValueError):
        raise ValueError(f"periodic must map coordinate indices to periods, e.g. {{0: 2 * math.pi}}, got {periodic!r}")
    out = {}
    for k, p in items:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k < dim:
            raise ValueError(f"periodic: coordinate {k!r} is not an index in 0..{dim - 1}")
        if isinstance(p, bool) or not isinstance(p, (int, float, np.floating, np.integer)) or not (
                math.isfinite(p) and p > 0):
            raise ValueError(f"periodic: the period of coordinate {k} must be a positive number, got {p!r}")
        out[int(k)] = float(p)
    return out


def period_vector(system) -> torch.Tensor:
    """The periods of ``system``'s coordinates (:attr:`ODESystem.periodic`) as a ``(dim,)`` tensor, 0 where
    a coordinate is not periodic."""
    per = torch.zeros(system.dim, dtype=DTYPE)
    for k, p in getattr(system, "periodic", {}).items():
        per[k] = p
    return per


def period_shift(d: torch.Tensor, per) -> torch.Tensor:
    """The whole periods to take off offsets ``d`` so that each periodic coordinate lies on its copy nearest 0.

    ``d - period_shift(d, per)`` is the wrapped offset: the one rule for wrapping periodic
    coordinates (labels, events, the orbit watch).  ``per`` broadcasts against ``d`` (the
    :func:`period_vector`, or one coordinate's period on rows); where it is 0 the coordinate is not
    periodic and its shift is 0.
    """
    per = torch.as_tensor(per, dtype=d.dtype)
    on = per > 0
    safe = torch.where(on, per, torch.ones_like(per))
    return torch.where(on, safe * torch.round(d / safe), 0.0)


def as_batch(z, dim: int, name: str = "z") -> torch.Tensor:
    """Validate points and return them as a ``(batch, dim)`` float64 tensor.

    Parameters
    ----------
    z : array_like or torch.Tensor
        One point ``(dim,)`` or a batch ``(batch, dim)``.
    dim : int
        Expected number of coordinates.
    name : str
        Name used in error messages.

    Raises
    ------
    ValueError
        If the shape is wrong or any entry is NaN or infinite.
    """
    if isinstance(z, torch.Tensor):
        t = z.detach().to(DTYPE)
    else:
        try:
            t = torch.as_tensor(np.asarray(z, dtype=np.float64))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name} must be numeric, got {type(z).__name__}: {exc}") from None
    if t.ndim == 1:
        t = t.unsqueeze(0)
    if t.ndim != 2 or t.shape[1] != dim:
        raise ValueError(
            f"{name} must have shape (batch, {dim}) or ({dim},), got {tuple(t.shape)}"
        )
    bad = ~torch.isfinite(t)
    if bad.any():
        row, col = (int(i) for i in torch.nonzero(bad)[0])
        raise ValueError(f"{name}[{row}, {col}] is {t[row, col].item()}: points must be finite")
    return t


def hurwitz_eigenvalues(A, error: type[Exception] = ValueError) -> np.ndarray:
    """The eigenvalues of the Jacobian ``A`` when all lie in the open left half-plane.

    The one stability check of an equilibrium (the plant refuses an unstable operating point,
    the Lyapunov initial region needs a Hurwitz ``A``).

    Raises
    ------
    error
        "the Jacobian at the equilibrium is not Hurwitz", with the eigenvalues, when one is
        not finite or has a real part >= 0.
    """
    ev = np.linalg.eigvals(np.asarray(A, dtype=np.float64))
    if not np.all(np.isfinite(ev)) or ev.real.max() >= 0:
        raise error(
            f"the Jacobian at the equilibrium is not Hurwitz, so the equilibrium is not asymptotically "
            f"stable (eigenvalues {np.round(ev, 4).tolist()})"
        )
    return ev


class ODESystem:
    """Batched dynamics ``dx/dt = f(t, x)`` with an equilibrium and a domain box.

    Parameters
    ----------
    f : callable
        ``f(t, x) -> dx/dt`` on torch float64 tensors: ``t`` of shape ``(batch,)`` [s], ``x`` and
        the result of shape ``(batch, dim)``.  It must be vectorised over the batch and must not
        mix samples.
    dim : int
        State dimension.
    equilibrium : array_like, shape (dim,), or None
        The equilibrium whose region of attraction is studied.  ``None`` for a system studied only
        for its attractors (:func:`solvers.attractor_labels`), which may have no equilibrium at all
        (a forced oscillator); the initial region, TLRoA and settle labels then refuse it.
    lower, upper : array_like, shape (dim,)
        Domain box for sampling, slices and the surrogate's input scaling.
    names : sequence of str, optional
        Coordinate names (default ``x1 .. xn``).
    units : sequence of str, optional
        Coordinate units, used on plot axes (default ``"-"``).
    escape : (array_like, array_like), optional
        Box outside which a trajectory counts as diverged and stops early.  Default: the domain
        widened by its own width on each side.
    name : str
        A short name for reports.
    fixed_point : bool
        Check that ``f(0, equilibrium)`` vanishes (default).  ``False`` for a system whose
        ``equilibrium`` is only where its trajectories start (a fault-on system).
    periodic : mapping of int to float, optional
        Coordinates that are angles, and their periods: ``{0: 2 * math.pi}``.  Labels may then
        count a settle at the equilibrium modulo the period as settled
        (``label_details(..., modulo_period=True)``); by default they stay strict.  The default
        escape box does not bound them (an angle may wind any number of periods).
    forcing_period : float, optional
        The period [s] of ``f`` in ``t`` where ``f`` is forced periodically (``A cos(omega t)``:
        ``2 pi / omega``), checked on a few points of the box.  Attractor labels then sample the
        runs stroboscopically, at fixed phases of the forcing (:func:`solvers.attractor_labels`).

    Raises
    ------
    ValueError
        Naming the problem: ``f`` not callable, a bad ``dim``, box or equilibrium, a box that is
        flat in a coordinate, ``f`` returning another shape or dtype, ``f(equilibrium)`` not 0, or
        a ``forcing_period`` that is not a period of ``f``.
    """

    #: The declared period [s] of ``f`` in ``t`` (``forcing_period``), or None: not forced periodically.
    forcing_period: float | None = None
    #: Periodic coordinates and their periods (``{index: period}``); none unless declared.
    periodic: dict = {}
    #: Whether labels stop a run that has converged onto a periodic orbit, as not settling, by
    #: default (:class:`solvers.ode.orbits.OrbitWatch`; only where ``f`` does not depend on time).
    #: Off: a run that shadows a *saddle* orbit (one that attracts in some directions and repels
    #: in others, a basin boundary in three or more dimensions) looks converged for hundreds of
    #: turns before it leaves, and the watch would stop it as not settling.  ``orbit_exit=True``
    #: asks for the watch where every orbit the runs may meet attracts.
    watch_orbits: bool = False

    def __init__(
        self,
        f: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
        dim: int,
        equilibrium,
        lower,
        upper,
        names: Sequence[str] | None = None,
        units: Sequence[str] | None = None,
        *,
        escape=None,
        name: str = "system",
        fixed_point: bool = True,
        periodic=None,
        forcing_period: float | None = None,
    ) -> None:
        if not callable(f):
            raise ValueError("f must be callable as f(t, x)")
        dim = positive_int("dim", dim)
        self._f = f
        self._f_checked = False
        self.name = str(name)
        self._set_geometry(int(dim), equilibrium, lower, upper, names, units, escape)
        self.periodic = _periods(periodic, int(dim))
        if escape is None:  # an angle may wind any number of periods: no escape bound on it
            for k in self.periodic:
                self.escape_lower[k], self.escape_upper[k] = -np.inf, np.inf
        if forcing_period is not None:
            self.forcing_period = positive_number("forcing_period [s]", forcing_period)
            self._check_forcing_period()
        if fixed_point and self.z0 is not None:
            self._check_fixed_point()

    def _sample_points(self) -> torch.Tensor:
        """The equilibrium (where there is one), up to 256 corners of the box and its centre."""
        idx = np.arange(2 ** min(self.dim, 8))  # corners by the bits of their index, never all 2^d of them
        corners = np.where((idx[:, None] >> np.arange(self.dim)) & 1, self.upper, self.lower)
        pts = [corners, 0.5 * (self.lower + self.upper)[None]]
        return torch.as_tensor(np.vstack(pts if self.z0 is None else [self.z0[None], *pts]), dtype=DTYPE)

    def _check_forcing_period(self, rtol: float = 1e-9) -> None:
        """``f(t + forcing_period, x) = f(t, x)`` at the box's corners and centre, at a few ``t``."""
        x = self._sample_points()
        stage = torch.zeros(len(x), dtype=torch.long)
        T = self.forcing_period
        with torch.no_grad():
            for t in (0.0, 0.3 * T, 0.71 * T):
                tt = torch.full((len(x),), t, dtype=DTYPE)
                a, b = self._rhs_of_points(tt, x, stage), self._rhs_of_points(tt + T, x, stage)
                scale = float(torch.nan_to_num(a.abs(), posinf=0.0).max()) + 1e-300
                gap = float(torch.nan_to_num((a - b).abs(), nan=float("inf")).max())
                if gap > rtol * scale:
                    raise ValueError(
                        f"system {self.name!r}: forcing_period = {T:g} s is not a period of f in t (f(t + T, x) "
                        f"differs from f(t, x) by {gap:.3g} at t = {t:g} s, against {scale:.3g}): give the forcing's "
                        "period, e.g. 2 * math.pi / omega for cos(omega * t)")

    def _rhs_of_points(self, t: torch.Tensor, z: torch.Tensor, stage: torch.Tensor) -> torch.Tensor:
        """The right-hand side at points ``z`` of a system whose state is its coordinates, its parameter columns
        (:attr:`n_parameters`) passed as the integrator passes them; their rates (0) left out."""
        zc, params = self.split_parameters(z)
        return self.rhs_with_parameters(t, zc, stage, params)

    def _check_fixed_point(self, rtol: float = 1e-8) -> None:
        """``f(0, equilibrium)`` must vanish: relative to ``f``'s size on the box, at most ``rtol``.

        A slightly wrong equilibrium would otherwise surface as an initial region that never
        satisfies dV/dt < 0.  The scale is the largest ``|f_i|`` over the box's corners and
        centre (2^d + 1 points, at most 257).
        """
        x = self._sample_points()
        with torch.no_grad():
            fx = self._rhs_of_points(torch.zeros(len(x), dtype=DTYPE), x, torch.zeros(len(x), dtype=torch.long))
        f0 = fx[0].abs()
        scale = float(fx[1:].abs().max()) if torch.isfinite(fx[1:]).all() else float("inf")
        if not bool(torch.isfinite(f0).all()) or float(f0.max()) > rtol * max(scale, 1e-300):
            k = int(torch.argmax(torch.nan_to_num(f0, nan=float("inf"))))
            raise ValueError(
                f"system {self.name!r}: f(equilibrium) = {fx[0].tolist()} is not 0 (|f_{k + 1}| = {float(f0[k]):.3g}, "
                f"against {scale:.3g} on the box): give the equilibrium the flow rests at, e.g. found with "
                "scipy.optimize.root"
            )

    # ------------------------------------------------------------------ geometry
    def _set_geometry(self, dim, equilibrium, lower, upper, names, units, escape) -> None:
        self.dim = dim
        self.z0 = None if equilibrium is None else _vector(equilibrium, dim, "equilibrium")
        self.box = Box(lower, upper, names, units, dim=dim)
        self.lower, self.upper = self.box.lower, self.box.upper
        self.names, self.units = self.box.names, self.box.units
        if self.z0 is not None and (np.any(self.z0 < self.lower) or np.any(self.z0 > self.upper)):
            raise ValueError(f"equilibrium {self.z0.tolist()} lies outside the domain box")
        if escape is None:
            width = self.upper - self.lower
            self.escape_lower, self.escape_upper = self.lower - width, self.upper + width
        else:
            self.escape_lower = np.asarray(escape[0], dtype=np.float64).reshape(dim)
            self.escape_upper = np.asarray(escape[1], dtype=np.float64).reshape(dim)
            if np.isnan(self.escape_lower).any() or np.isnan(self.escape_upper).any():
                raise ValueError("the escape box must not contain NaN (use +-inf for no bound)")
            if np.any(self.escape_lower > self.lower) or np.any(self.escape_upper < self.upper):
                raise ValueError("the escape box must contain the domain box")

    @property
    def equilibrium(self) -> np.ndarray | None:
        """The equilibrium in analysis coordinates, shape ``(dim,)``; None where the system has none."""
        return None if self.z0 is None else self.z0.copy()

    def require_equilibrium(self, what: str) -> np.ndarray:
        """The equilibrium, or ValueError naming ``what`` needs one (a system built with ``equilibrium=None``)."""
        if self.z0 is None:
            raise ValueError(f"system {self.name!r} has no equilibrium (equilibrium=None): {what} needs one; "
                             "its attractors are labelled by solvers.attractor_labels")
        return self.z0

    @property
    def labels(self) -> tuple[str, ...]:
        """Axis labels ``"name [unit]"``."""
        return tuple(f"{n} [{u}]" for n, u in zip(self.names, self.units))

    def describe(self) -> dict:
        """JSON-able description that identifies the system (hashed by :attr:`fingerprint`)."""
        f = self._f
        code = getattr(f, "__code__", None)
        return {
            "kind": "ODESystem",
            "name": self.name,
            "f": f"{getattr(f, '__module__', '?')}.{getattr(f, '__qualname__', type(f).__name__)}",
            "code": hashlib.sha256(code.co_code).hexdigest() if code is not None else None,
            "dim": self.dim,
            "equilibrium": None if self.z0 is None else self.z0.tolist(),
            **({} if self.forcing_period is None else {"forcing_period": self.forcing_period}),
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "names": list(self.names),
        }

    @property
    def fingerprint(self) -> str:
        """SHA-256 of :meth:`describe`, to check that a model or dataset belongs to this system."""
        blob = json.dumps(self.describe(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def in_domain(self, z: torch.Tensor) -> torch.Tensor:
        """Boolean ``(batch,)``: which points lie inside the domain box."""
        return self.box.contains(z)

    # ------------------------------------------------------------------ points
    def check_z(self, z, name: str = "z") -> torch.Tensor:
        """Validate analysis-coordinate points; return a ``(batch, dim)`` float64 tensor."""
        return as_batch(z, self.dim, name)

    def is_state(self, z: torch.Tensor) -> torch.Tensor:
        """Boolean ``(batch,)``: which rows are valid states (finite here)."""
        return torch.isfinite(z).all(dim=1)

    def check_domain(self, z: torch.Tensor, name: str = "z") -> None:
        """Raise ``ValueError`` naming the first point outside the domain box."""
        self.box.check(z, name)

    # ------------------------------------------------------------------ integration interface
    # These four are the integrator's view; users work with z.
    n_stages: int = 1
    #: Trailing columns of a point that are parameters of its sample, not coordinates (a family's member
    #: index, :class:`~solvers.plant.family.PlantFamily`): the integrator does not integrate them; it
    #: calls ``rhs(t, x, stage, params)`` and ``jump(x, t, old, new, params)`` with them (shape
    #: ``(batch, n_parameters)``, the rows of ``x``), :meth:`to_state` and :meth:`to_z` map the other
    #: columns, and events and every output point carry them again.
    n_parameters: int = 0
    _f_checked: bool = False  # set by the first call of rhs
    switch_times: tuple[float, ...] = ()

    def split_parameters(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Points ``z`` ``(batch, dim)`` as their coordinates and their parameter columns (:attr:`n_parameters`,
        the trailing ones; None where the system has none)."""
        P = int(self.n_parameters)
        if not P:
            return z, None
        return z[:, : z.shape[1] - P], z[:, z.shape[1] - P:]

    def rhs_with_parameters(self, t: torch.Tensor, x: torch.Tensor, stage: torch.Tensor,
                            params: torch.Tensor | None) -> torch.Tensor:
        """:meth:`rhs` of the states ``x``, given their rows' parameter columns ``params`` where the system has
        them (None: it has none)."""
        return self.rhs(t, x, stage) if params is None else self.rhs(t, x, stage, params)

    def jump_with_parameters(self, x: torch.Tensor, t: torch.Tensor, old: torch.Tensor, new: torch.Tensor,
                             params: torch.Tensor | None) -> torch.Tensor:
        """:meth:`jump` of the states ``x``, given their rows' parameter columns ``params`` where the system has
        them (None: it has none)."""
        return self.jump(x, t, old, new) if params is None else self.jump(x, t, old, new, params)

    @property
    def state_dim(self) -> int:
        """Dimension of the integration state."""
        return self.dim

    @property
    def lookahead_rows(self) -> int:
        """Rows per :meth:`lookahead_state` call whose working set stays in cache: a power of two near
        :data:`LOOKAHEAD_CELLS` over the state's dimension squared, at least 1,024 (16,384 at
        dimension 4, 2,048 at 12)."""
        return max(1024, 1 << round(math.log2(LOOKAHEAD_CELLS / max(1, int(self.state_dim)) ** 2)))

    def to_state(self, z: torch.Tensor, t: torch.Tensor, stage: torch.Tensor) -> torch.Tensor:
        """Map analysis coordinates to the integration state (identity here)."""
        return z

    def to_z(self, x: torch.Tensor, t: torch.Tensor, stage: torch.Tensor) -> torch.Tensor:
        """Map the integration state to analysis coordinates (identity here)."""
        return x

    def rhs(self, t: torch.Tensor, x: torch.Tensor, stage: torch.Tensor) -> torch.Tensor:
        """Right-hand side on the integration state; ``stage`` is each sample's stage index.

        The first call checks that ``f`` returns a float64 tensor of the shape of ``x`` (a wrong
        shape would otherwise be broadcast into wrong labels).
        """
        dx = self._f(t, x)
        if not self._f_checked:
            if not isinstance(dx, torch.Tensor) or tuple(dx.shape) != tuple(x.shape) or dx.dtype != x.dtype:
                got = (f"shape {tuple(dx.shape)} and dtype {dx.dtype}" if isinstance(dx, torch.Tensor)
                       else type(dx).__name__)
                hint = ""
                if isinstance(dx, torch.Tensor) and dx.dtype != x.dtype and tuple(dx.shape) == tuple(x.shape):
                    hint = (f" (the input x was {x.dtype}; a constant made without dtype=x.dtype, e.g. "
                            "torch.tensor([...]) or torch.zeros(n), turns the result into its own dtype)")
                raise ValueError(
                    f"f(t, x) of system {self.name!r} must return a tensor of x's shape {tuple(x.shape)} and "
                    f"dtype {x.dtype}, got {got}{hint}"
                )
            self._f_checked = True
        return dx

    def rk_kernel(self, tab):
        """A fused step of the Runge-Kutta pair ``tab``, or None (the default: the eager step).

        A system that has one returns ``kernel(tau, x, h, k1, d, rtol, atol) -> (x_new,
        err_norm, f_new)`` or None per call, meaning what :func:`~solvers.ode.tableaux.rk_step`
        and :func:`~solvers.ode.controller.error_norm` give on ``d * f(d * tau, x)``; where the
        kernel returns None, :func:`~solvers.ode.integrator.integrate` takes the eager step.
        """
        return None

    def rk_loop(self, tab):
        """A compiled pass of the integrator's whole loop for ``tab``, or None (the default: the eager loop).

        The engine protocol of :func:`~solvers.ode.integrator.integrate`: where a system returns one
        (a plant with ``engine="compiled"``), single-stage runs without dense output whose events
        all have a rows form call ``loop(tau, X, K1, h, eprev, code, ev, stage, tau_end, steps,
        accepted, *, d, ctrl, h_cap, max_steps, events, escape)`` on rows ``(dim, batch)``
        (:meth:`solvers.plant.compiled.CompiledStep.loop`); a call that returns None (compilation
        failed) hands the rest of the run to the eager loop.
        """
        return None

    def label_events(self, ellipsoid, horizon: float) -> tuple:
        """Terminal events that prove a trajectory will *not* enter ``ellipsoid`` by ``horizon``.

        For a general system, where it declares periodic coordinates, one: the point lies in a
        copy of the ellipsoid shifted by whole periods (``m != 0``).  The dynamics are periodic
        in those coordinates and the ellipsoid (a sublevel set of a Lyapunov function) is
        positively invariant, so the trajectory stays in that copy and settles at the shifted
        equilibrium, never at this one.  Otherwise none (divergence is caught by the escape box);
        a system that knows more about its dynamics (bounded speeds) returns more early exits here.
        """
        if not self.periodic:
            return ()
        per = period_vector(self)
        centre, last = torch.as_tensor(ellipsoid.center, dtype=DTYPE), self.n_stages - 1

        def copy(t, z, stage):  # the copy nearest the point, as the wrapped region event takes it
            shift = period_shift(z - centre, per)
            return (shift != 0).any(1) & ellipsoid.contains(z - shift) & (stage == last)

        return (Event("settled at a periodic copy of the equilibrium", copy, outcome=Outcome.SETTLED_ELSEWHERE),)

    def jump(self, x: torch.Tensor, t: torch.Tensor, old: torch.Tensor, new: torch.Tensor) -> torch.Tensor:
        """Map the integration state across a switch from stage ``old`` to ``new`` (identity here)."""
        return x

    def vector_field(self, z: torch.Tensor, t: float = 0.0) -> torch.Tensor:
        """dz/dt in analysis coordinates, in the last (final) stage, for Jacobians and dV/dt.

        Parameters
        ----------
        z : torch.Tensor, shape (batch, dim)
            Points in analysis coordinates (their parameter columns, :attr:`n_parameters`, have rate 0).
        t : float
            Time [s] (only systems with explicit time dependence use it).
        """
        tt = torch.full((z.shape[0],), float(t), dtype=DTYPE)
        st = torch.full((z.shape[0],), self.n_stages - 1, dtype=torch.long)
        zc, params = self.split_parameters(z)
        x = self.to_state(zc, tt, st)
        dx = self.rhs_with_parameters(tt, x, st, params)
        dz = dx if type(self).to_z is ODESystem.to_z else self.to_z_tangent(x, dx, tt, st)  # the state is z, or not
        return dz if params is None else torch.cat([dz, torch.zeros_like(params)], 1)

    def to_z_tangent(self, x: torch.Tensor, dx: torch.Tensor, t: torch.Tensor, stage: torch.Tensor) -> torch.Tensor:
        """The derivative of :meth:`to_z` at ``x`` along ``dx`` (the chain rule of :meth:`vector_field`).

        By forward-mode differentiation here; a system whose map has a closed-form derivative
        gives it instead.
        """
        with forward_ad.dual_level():
            out = self.to_z(forward_ad.make_dual(x, dx), t, stage)
            return forward_ad.unpack_dual(out).tangent

    def lookahead_state(self, z: torch.Tensor, duration: float, steps: int) -> torch.Tensor:
        """The integration state after ``duration`` [s] of the flow from each row of ``z``, started at t = 0.

        Classical RK4 steps (:data:`~solvers.ode.tableaux.RK4`) of equal size within each stage, with
        no error control, events or escape box: a fixed, smooth map of the point within each stage,
        cheap enough to be a surrogate's input features (``surrogate.StabilitySurrogate``'s
        ``lookahead``), not a simulation (:func:`~solvers.ode.integrator.integrate` is that).  A
        staged system's switch instants before ``duration`` cut the look ahead into segments: the
        steps land on each switch, and the state crosses it through :meth:`jump`, as the
        integrator's does (one at ``duration`` itself too).  A row whose flow overflows comes back
        non-finite.  :mod:`solvers.ode.lookahead` takes the same map in parts.

        Parameters
        ----------
        z : torch.Tensor, shape (batch, dim)
            Points in analysis coordinates.
        duration : float
            How far to look ahead [s], > 0.
        steps : int
            RK4 steps, >= 1: all of them in a system of one stage; a staged system's segments share
            them by length, at least one each.

        Returns
        -------
        torch.Tensor, shape (batch, state_dim), float64
        """
        return self.lookahead_advance(self.lookahead_begin(z), duration, steps,
                                      self.lookahead_total_steps(duration, steps)).x

    def lookahead_begin(self, z: torch.Tensor) -> LookAheadState:
        """The rows of points ``z`` (analysis coordinates) at the start of a look ahead, for
        :meth:`lookahead_advance`."""
        return begin(self, z)

    def lookahead_advance(self, state: LookAheadState, duration: float, steps: int, to_step: int) -> LookAheadState:
        """``state`` taken on to ``to_step`` of the RK4 steps of :meth:`lookahead_state` ``(duration [s], steps)``:
        by parts, the same arithmetic as one call (:func:`solvers.ode.lookahead.advance`)."""
        return advance(self, state, duration, steps, to_step)

    def lookahead_total_steps(self, duration: float, steps: int) -> int:
        """RK4 steps a look ahead of ``(duration [s], steps)`` takes: ``steps`` in a system of one stage."""
        return total_steps(self, duration, steps)

    def jacobian(self, z=None) -> np.ndarray:
        """Jacobian d(dz/dt)/dz at ``z`` (default: the equilibrium), by automatic differentiation."""
        zz = torch.as_tensor(self.require_equilibrium("the Jacobian at the equilibrium") if z is None
                             else np.asarray(z, dtype=np.float64), dtype=DTYPE)
        return torch.autograd.functional.jacobian(lambda v: self.vector_field(v.unsqueeze(0))[0], zz).numpy()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, dim={self.dim}, fingerprint={self.fingerprint})"
