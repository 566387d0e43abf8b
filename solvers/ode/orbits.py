"""Early exit on periodic orbits: a run that has converged onto one stops, as not settling.

A trajectory drawn to a periodic orbit (a pendulum that keeps rotating, a stick-slip cycle) never
settles at an equilibrium, yet a forward run would go on to its horizon.  :class:`OrbitWatch`
follows each sample through a Poincaré section of its own: the hyperplane through an *anchor*,
a point of the trajectory, normal to the flow there, taken within ``radius`` of the anchor.  Each
crossing in the flow's direction is a return ``c_1, c_2, ...`` of the section's return map (placed
by cubic Hermite interpolation of the step that crosses).  With ``delta_k = |c_k - c_(k-1)|`` and
``q = delta_k / delta_(k-1)``, returns that contract (``q < 1``) lie about
``delta_k q / (1 - q)`` from the map's fixed point, the orbit's crossing.  ``returns`` consecutive
returns with ``delta_k <= tol`` and that estimate ``<= tol`` (or ``delta_k <= floor``, the noise of
the crossings on the orbit itself), where a move of ``delta_k`` (``floor``) at every turn up to the
run's end (``t_end``) could not reach the initial region (``reach``), converging elsewhere than
onto the equilibrium (``gap``) and not each farther from the last than that one was from its own
(``q > 1`` ``returns`` times in a row, above ``floor / 100``: a run leaving an unstable orbit),
stop the sample with the event.

Why a settling run is not taken for an orbit: the returns of a trajectory spiralling into an
equilibrium contract towards the equilibrium, so the estimate is its distance from there and the
limit the equilibrium itself; where the spiral is so slow that the crossings' noise gives chance
ratios ``q < 1``, the run is still stopped only if moving by its last return's step at every turn
until ``t_end`` could not bring it into the initial region (a spiral's steps shrink as it closes in);
returns near an *unstable* orbit (in the plane, a basin's boundary) grow, ``q > 1`` at every
return, however small they are (only a run within about ``floor`` of such an orbit, whose label
the integrator's tolerance decides too, can pass for one on it); a run that has not yet reached
an attracting orbit gives returns that still move.  Distances are measured in units of the domain
box's widths, periodic coordinates to the nearest copy.  What it assumes: the dynamics do not
depend on time (checked on a few points by :func:`autonomous`; a time-dependent system is not
watched), and returns that contract for ``returns`` revolutions keep contracting (in more than
two dimensions a run that shadows a *saddle* orbit to within ``tol`` for that long is called not
settling: its returns contract along the orbit's stable directions while it drifts away along an
unstable one too slowly to show, for hundreds of turns where the orbit repels weakly, so the watch
is off by default, :attr:`ODESystem.watch_orbits`, and asked for only where the orbits attract).

The anchor is the sample's first point in the last stage; where no ``returns`` returns have
come within ``window`` [s] of it, and the last return did not agree, the anchor moves to the
current point and the window doubles, so an orbit of any period is found once the anchor sits
close to it.
"""

from __future__ import annotations

import numpy as np
import torch

from .checks import positive_number
from .events import Event
from .status import Outcome
from .system import DTYPE, ODESystem, period_shift, period_vector

__all__ = ["OrbitWatch", "autonomous"]

#: Returns that must agree, consecutive, before a run counts as on a periodic orbit.
ORBIT_RETURNS = 3
#: Agreement of the returns, in units of the domain box's widths.
ORBIT_TOL = 1e-3
#: Returns that agree this well (box widths) count also where they do not contract: the noise of
#: the crossings (interpolation, the integrator's error) on the orbit itself, ~1e-5 at 1e-8 / 1e-6.
ORBIT_FLOOR = 1e-4
#: How near the anchor a crossing of its section counts (box widths).
ORBIT_RADIUS = 0.1
#: Returns that converge within this of the equilibrium (box widths) spiral into it: no orbit.
ORBIT_GAP = 1e-2


def autonomous(system: ODESystem, times=(0.0, 0.37, 1.9, 11.3)) -> bool:
    """Whether ``system``'s right-hand side in its last stage is the same at a few times (on the
    equilibrium, the box's centre and six points drawn in the box)."""
    pts = np.vstack([p for p in (system.equilibrium, 0.5 * (system.lower + system.upper)) if p is not None]
                    + [np.random.default_rng(0).uniform(system.lower, system.upper, (6, system.dim))])
    z = torch.as_tensor(pts, dtype=DTYPE)
    with torch.no_grad():
        f = [system.vector_field(z, t) for t in times]
    return all(bool(torch.allclose(f[0], g, rtol=1e-12, atol=0.0, equal_nan=True)) for g in f[1:])


class OrbitWatch:
    """Per-sample watch for convergence onto a periodic orbit, as an integrator :class:`Event`.

    Parameters
    ----------
    system : ODESystem
        The dynamics (its domain box sets the units of distance, its periodic coordinates wrap).
    batch : int
        Samples of the run (the integrator's sample indices ``0 .. batch - 1``).
    window : float
        First time [s] a sample's anchor waits for its returns before it moves (then doubled).
    tol, floor, radius, gap : float
        :data:`ORBIT_TOL`, :data:`ORBIT_FLOOR`, :data:`ORBIT_RADIUS`, :data:`ORBIT_GAP`, in box widths.
    returns : int
        :data:`ORBIT_RETURNS`.
    t_end : float
        Time the run ends [s], positive and finite: every stop asks that the return's move, kept up
        at every turn until ``t_end``, could not reach the initial region (with no end no run could
        be stopped, so there is no default).
    reach : float
        How far the initial region reaches from the equilibrium [box widths] (default 0).

    Notes
    -----
    The memory of each sample is held in the order of the integrator's working set and moved
    back to the full batch only when that set is compacted (a new ``idx``), so that a step costs
    a few element-wise passes, not a gather and scatter of every array.  One watch serves one
    :func:`~solvers.ode.integrator.integrate` call.
    """

    #: The per-sample memory: the last point seen (its time, offset from the anchor in box widths,
    #: side of the section), the anchor (time, point, unit normal, window [s]) and the returns
    #: (the last one from the anchor, its distance from the one before, the runs of agreeing ones and
    #: of ones farther from their predecessor than it was from its own).
    FIELDS = ("t_last", "u_last", "s_last", "t_anchor", "anchor", "normal", "window", "c_last", "t_return",
              "delta_last", "hits", "rises")

    def __init__(self, system: ODESystem, batch: int, window: float, *, tol: float = ORBIT_TOL,
                 floor: float = ORBIT_FLOOR, radius: float = ORBIT_RADIUS, returns: int = ORBIT_RETURNS,
                 gap: float = ORBIT_GAP, t_end: float, reach: float = 0.0) -> None:
        d, nan = system.dim, float("nan")
        self.system, self.last = system, system.n_stages - 1
        self.width = torch.as_tensor(system.upper - system.lower, dtype=DTYPE)
        self.per = period_vector(system) / self.width  # the periods in box widths (0: not periodic)
        self.wrap = self.per > 0
        self.one = torch.ones(d, dtype=DTYPE)  # row sums as products with it: over a few columns, a
        # reduction along dim 1 costs several times a matrix-vector product
        # a system without an equilibrium: returns that converge do so onto an orbit
        eq = system.equilibrium
        self.z0 = None if eq is None else torch.as_tensor(eq, dtype=DTYPE) / self.width
        self.gap, self.t_end, self.reach = float(gap), positive_number("t_end [s]", t_end), float(reach)
        self.tol, self.floor, self.radius, self.returns = float(tol), float(floor), float(radius), int(returns)
        vec, mat = (lambda v: torch.full((batch,), v, dtype=DTYPE)), (lambda: torch.zeros((batch, d), dtype=DTYPE))
        self._full = {"t_last": vec(nan), "u_last": mat(), "s_last": vec(0.0), "t_anchor": vec(nan),
                      "anchor": mat(), "normal": mat(), "window": vec(float(window)), "c_last": mat(),
                      "t_return": vec(nan),
                      "delta_last": vec(float("inf")), "hits": torch.zeros(batch, dtype=torch.long),
                      "rises": torch.zeros(batch, dtype=torch.long)}
        self._idx = None
        self.m: dict[str, torch.Tensor] = {}

    def event(self) -> Event:
        """The terminal event (sample-indexed) for :func:`~solvers.ode.integrator.integrate`."""
        return Event("converged to a periodic orbit", self, indexed=True, outcome=Outcome.PERIODIC_ORBIT)

    def _align(self, idx: torch.Tensor) -> None:
        """Hold the memory in the order of the working set ``idx`` (written back for the old one)."""
        if self._idx is not None:
            for k in self.FIELDS:
                self._full[k][self._idx] = self.m[k]
        self.m = {k: self._full[k][idx] for k in self.FIELDS}
        self._idx = idx

    def _wrapped(self, u: torch.Tensor) -> torch.Tensor:
        """Offsets ``u`` [box widths] with their periodic coordinates to the nearest copy."""
        return u - period_shift(u, self.per)

    def _flow(self, z: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return self.system.vector_field(z) / self.width

    def __call__(self, t: torch.Tensor, z: torch.Tensor, stage: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        if idx is not self._idx:
            self._align(idx)
        m = self.m
        # a rejected or frozen row shows its last point again: only new points move the watch
        new = (t != m["t_last"]) & (stage == self.last) & torch.isfinite((z * 0) @ self.one)
        # an anchor moves once its window is over, unless its returns are agreeing now
        fresh = new & (torch.isnan(m["t_anchor"]) | ((t - m["t_anchor"] > m["window"]) & (m["hits"] == 0)))
        u = self._wrapped(z / self.width - m["anchor"])
        s = (u * m["normal"]) @ self.one
        cross = new & ~fresh & (m["s_last"] < 0) & (s >= 0)
        if bool(cross.any()):
            # a crossing of the section near the anchor (the secant's, within ``radius``), by a step
            # that does not jump a periodic coordinate's seam half a period from the anchor
            c = cross.nonzero().squeeze(1)
            u0, u1, s0 = m["u_last"][c], u[c], m["s_last"][c]
            p = u0 + (u1 - u0) * (s0 / (s0 - s[c])).unsqueeze(1)
            seam = (((u1 - u0).abs() > 0.5 * self.per) & self.wrap).any(1)
            cross[c] = ((p * p) @ self.one < self.radius * self.radius) & ~seam
        if bool(cross.any()):
            self._returns(cross.nonzero().squeeze(1), t, z, u, s)
        if bool(fresh.any()):
            f = fresh.nonzero().squeeze(1)
            m["window"][f] = torch.where(torch.isnan(m["t_anchor"][f]), m["window"][f], 2 * m["window"][f])
            m["t_anchor"][f] = t[f]
            m["anchor"][f] = z[f] / self.width
            g = self._flow(z[f])
            m["normal"][f] = g / g.norm(dim=1, keepdim=True).clamp_min(1e-300)
            m["c_last"][f] = 0.0
            m["t_return"][f] = float("nan")
            m["delta_last"][f] = float("inf")
            m["hits"][f] = 0
            m["rises"][f] = 0
            u[f], s[f] = 0.0, 0.0
        m["u_last"] = torch.where(new.unsqueeze(1), u, m["u_last"])
        m["s_last"] = torch.where(new, s, m["s_last"])
        m["t_last"] = torch.where(new, t, m["t_last"])
        return (m["hits"] >= self.returns) & (m["rises"] < self.returns)

    def _returns(self, c: torch.Tensor, t, z, u, s) -> None:
        """Place the crossings of rows ``c`` on the section and score them as returns."""
        m = self.m
        u0, u1 = m["u_last"][c], u[c]
        h = (t[c] - m["t_last"][c]).unsqueeze(1)
        # slopes at both ends of the crossing step (in box widths per second), for a cubic Hermite
        # interpolant of it; the previous point is rebuilt from its offset to the anchor
        f0, f1 = self._flow((u0 + m["anchor"][c]) * self.width), self._flow(z[c])
        # the interpolant as u0 + a1 x + a2 x^2 + a3 x^3 over the step's fraction x, its side of the
        # section a scalar cubic in x: the secant's crossing, refined by Newton on that cubic
        a1, d = h * f0, u1 - u0
        a2, a3 = 3 * d - 2 * a1 - h * f1, -2 * d + a1 + h * f1
        n = m["normal"][c]
        g0, g1, g2, g3 = ((a * n) @ self.one for a in (u0, a1, a2, a3))
        s0, s1 = m["s_last"][c], s[c]
        x = -s0 / (s1 - s0)
        for _ in range(3):
            g, dg = ((g3 * x + g2) * x + g1) * x + g0, (3 * g3 * x + 2 * g2) * x + g1
            x = (x - g / torch.where(dg != 0, dg, 1.0)).clamp(0.0, 1.0)
        x = x.unsqueeze(1)
        point = ((a3 * x + a2) * x + a1) * x + u0
        delta = (point - m["c_last"][c]).norm(dim=1)
        q = delta / m["delta_last"][c]
        contracting = q < 1
        est = delta * q / torch.where(contracting, 1 - q, 1.0)
        first = torch.isinf(m["delta_last"][c])  # the first return after an anchor has no ratio yet
        # growth counts above the integrator's own drift (a steady 1e-11 a turn on an exact orbit)
        rise = ~first & (q > 1) & (delta > 1e-2 * self.floor)
        m["rises"][c] = torch.where(rise, m["rises"][c] + 1, torch.zeros_like(m["rises"][c]))
        # where the returns converge: not onto the equilibrium (a spiral into it), which is no orbit
        limit = point + (point - m["c_last"][c]) * torch.where(contracting, q / torch.where(contracting, 1 - q, 1.0),
                                                                0.0).unsqueeze(1)
        off = (torch.ones_like(contracting) if self.z0 is None
               else self._wrapped(limit + m["anchor"][c] - self.z0).norm(dim=1) > self.gap)
        # and only where even the return's own move (``floor`` where the returns merely agree to it), kept
        # up at every turn to the end of the run, could not bring the run to the initial region: a spiral
        # into the equilibrium slower than the crossings' noise gives chance ratios q < 1, no orbit
        t_cross = m["t_last"][c] + x.squeeze(1) * h.squeeze(1)
        turns = (self.t_end - t_cross) / (t_cross - m["t_return"][c])  # NaN without a return before: no
        away = (torch.full_like(delta, float("inf")) if self.z0 is None
                else self._wrapped(point + m["anchor"][c] - self.z0).norm(dim=1) - self.reach)
        converged = contracting & (est <= self.tol) & (away > delta * turns)
        still = (delta <= self.floor) & (away > self.floor * turns)
        ok = ~first & off & (delta <= self.tol) & (converged | still)
        m["hits"][c] = torch.where(ok, m["hits"][c] + 1, torch.zeros_like(m["hits"][c]))
        m["c_last"][c], m["delta_last"][c], m["t_return"][c] = point, delta, t_cross
