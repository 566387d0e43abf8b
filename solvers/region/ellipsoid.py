"""The initial region: a Lyapunov ellipsoid around the equilibrium (paper Section III-B).

``A = d f / d z`` at ``z0`` by automatic differentiation, ``P`` solves ``P A + A^T P + Q = 0``
and ``A_ini = {z : (z - z0)^T P (z - z0) <= c}``.  The ellipsoid is only useful if it is
positively invariant for the *nonlinear* system, so :func:`lyapunov_ellipsoid` checks
``dV/dt < 0`` on points of its surface and shrinks the level until it holds.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import torch

from ..ode.checks import positive_int, positive_number
from ..ode.system import DTYPE, ODESystem, hurwitz_eigenvalues

__all__ = ["Ellipsoid", "EllipsoidFamily", "lyapunov_ellipsoid", "quadratic_rows", "sphere_points"]


def sphere_points(n: int, dim: int, seed: int = 0) -> np.ndarray:
    """``n`` quasi-uniform unit vectors in ``dim`` dimensions (scrambled Sobol, Gaussian map).

    For ``dim == 2`` the points are equally spaced angles with a seeded random offset.
    """
    n = positive_int("n", n)
    if dim == 1:
        return np.where(np.arange(n) % 2 == 0, 1.0, -1.0).reshape(n, 1)
    if dim == 2:
        phi = (np.arange(n) + np.random.default_rng(seed).random()) * (2 * np.pi / n)
        return np.stack([np.cos(phi), np.sin(phi)], axis=1)
    from scipy.stats import norm, qmc  # here, not at import: scipy.stats costs a command's start half a second

    sob = qmc.Sobol(d=dim, scramble=True, seed=seed)
    m = int(np.ceil(np.log2(max(n, 2))))
    u = sob.random_base2(m)[:n]
    g = norm.ppf(np.clip(u, 1e-12, 1 - 1e-12))
    return g / np.linalg.norm(g, axis=1, keepdims=True)


def quadratic_rows(dz, P: torch.Tensor) -> torch.Tensor:
    """``dz^T P dz`` per sample on rows: ``dz`` a sequence of ``dim`` tensors ``(batch,)``, ``P`` ``(dim, dim)``.

    Element-wise operations only, the form the compiled engine fuses (events on rows,
    :class:`solvers.ode.events.Event`); :meth:`Ellipsoid.value` is the same on ``(batch, dim)``.
    """
    acc = None
    for j, dj in enumerate(dz):
        col = None
        for i, di in enumerate(dz):
            term = di * P[i, j]
            col = term if col is None else col + term
        acc = col * dj if acc is None else acc + col * dj
    return acc


@dataclass(frozen=True)
class Ellipsoid:
    """``{z : (z - center)^T P (z - center) <= level}`` in analysis coordinates.

    Attributes
    ----------
    center : ndarray, shape (dim,)
    P : ndarray, shape (dim, dim)
        Symmetric positive definite.
    level : float
        The level c [-].
    A : ndarray, shape (dim, dim)
        Jacobian at the center it was built from.
    Q : ndarray, shape (dim, dim)
    """

    center: np.ndarray
    P: np.ndarray
    level: float
    A: np.ndarray
    Q: np.ndarray

    @property
    def dim(self) -> int:
        return self.center.size

    def value(self, z) -> torch.Tensor:
        """``V(z) = (z - center)^T P (z - center)`` per point, shape (batch,)."""
        zz = torch.as_tensor(z, dtype=DTYPE)
        if zz.ndim == 1:
            zz = zz.unsqueeze(0)
        dz = zz - torch.as_tensor(self.center, dtype=DTYPE)
        return ((dz @ torch.as_tensor(self.P, dtype=DTYPE)) * dz).sum(1)

    def tensors(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(P, center, level)`` as float64 tensors, as an event's rows form takes its numbers.

        See :class:`solvers.ode.events.Event`.
        """
        return (torch.as_tensor(self.P, dtype=DTYPE), torch.as_tensor(self.center, dtype=DTYPE),
                torch.tensor(float(self.level), dtype=DTYPE))

    def contains(self, z) -> np.ndarray | torch.Tensor:
        """Boolean per point; a torch tensor for tensor input, else a numpy array."""
        inside = self.value(z) <= self.level
        return inside if isinstance(z, torch.Tensor) else inside.numpy()

    def sample_surface(self, n: int, seed: int = 0) -> np.ndarray:
        """``n`` quasi-uniform points on the surface ``V(z) = level``, shape (n, dim).

        Quasi-uniform unit vectors ``s`` (see :func:`sphere_points`) are mapped by
        ``z = center + sqrt(level) L^{-T} s`` with ``P = L L^T``: uniform in the ellipsoid's own
        metric, the natural parametrisation of the level set.
        """
        s = sphere_points(n, self.dim, seed)
        return self.from_sphere(s)

    def from_sphere(self, s: np.ndarray) -> np.ndarray:
        """Map unit vectors ``s`` (batch, dim) to the surface."""
        import scipy.linalg  # here: scipy's import stays off every command's start

        L = np.linalg.cholesky(self.P)
        y = scipy.linalg.solve_triangular(L.T, np.asarray(s, dtype=np.float64).T, lower=False).T
        return self.center + np.sqrt(self.level) * y

    def to_sphere(self, z: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`from_sphere` for surface points (normalised)."""
        L = np.linalg.cholesky(self.P)
        y = (np.asarray(z) - self.center) @ L
        return y / np.linalg.norm(y, axis=1, keepdims=True)


def lyapunov_ellipsoid(
    system: ODESystem,
    level: float = 1e-3,
    Q=None,
    *,
    check: bool = True,
    n_check: int = 4096,
    shrink: float = 0.5,
    max_shrink: int = 30,
    seed: int = 0,
) -> Ellipsoid:
    """The initial region ``A_ini`` of ``system`` (paper eq. 8-9).

    Parameters
    ----------
    system : ODESystem
    level : float
        Level c [-] (docs/model.md: 1e-3).
    Q : array_like, shape (dim, dim), optional
        Symmetric positive definite right-hand side of the Lyapunov equation (default identity).
    check : bool
        Verify ``dV/dt < 0`` at ``n_check`` surface points of the nonlinear system; if it fails,
        multiply the level by ``shrink`` (with a warning that says so) until it holds.
    n_check, shrink, max_shrink, seed
        Settings of that check.

    Raises
    ------
    ValueError
        If ``level`` or ``Q`` is invalid, the Jacobian at the equilibrium has an entry that is not
        finite (naming the system and the entries) or is not Hurwitz, or no level passes.
    """
    level = positive_number("level", level)
    dim = system.dim
    Qm = np.eye(dim) if Q is None else np.asarray(Q, dtype=np.float64)
    if Qm.shape != (dim, dim):
        raise ValueError(f"Q must be {dim} x {dim}, got {Qm.shape}")
    if not np.allclose(Qm, Qm.T) or np.linalg.eigvalsh((Qm + Qm.T) / 2).min() <= 0:
        raise ValueError("Q must be symmetric positive definite")
    z0 = torch.as_tensor(system.require_equilibrium("the Lyapunov initial region"), dtype=DTYPE)
    A = system.jacobian()
    bad = np.argwhere(~np.isfinite(A))
    if len(bad):
        where = ", ".join(f"[{i}, {j}] = {A[i, j]}" for i, j in bad[:6])
        where += f" and {len(bad) - 6} more" if len(bad) > 6 else ""
        raise ValueError(f"{system.name}: the Jacobian of f at the equilibrium is not finite ({where}): f is not "
                         "differentiable there (e.g. sqrt(x^2 + y^2) at 0), so no Lyapunov initial region follows")
    hurwitz_eigenvalues(A)
    import scipy.linalg  # here: scipy's import stays off every command's start

    # scipy solves A X + X A^H = Q; with A -> A^T and Q -> -Q this is P A + A^T P + Q = 0
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -Qm)
    P = (P + P.T) / 2
    ell = Ellipsoid(center=system.z0.copy(), P=P, level=float(level), A=A, Q=Qm)
    if not check:
        return ell
    for k in range(max_shrink + 1):
        zs = torch.as_tensor(ell.sample_surface(n_check, seed=seed), dtype=DTYPE)
        f = system.vector_field(zs)
        vdot = 2 * (((zs - z0) @ torch.as_tensor(P, dtype=DTYPE)) * f).sum(1)
        worst = float(vdot.max())
        if worst < 0:
            if k > 0:
                warnings.warn(
                    f"dV/dt >= 0 on the surface at level {level:g}; shrank the initial region to level "
                    f"{ell.level:.3g} where dV/dt < 0 at all {n_check} checked surface points",
                    stacklevel=2,
                )
            return ell
        ell = Ellipsoid(center=ell.center, P=P, level=ell.level * shrink, A=A, Q=Qm)
    raise ValueError(f"dV/dt < 0 fails on the ellipsoid surface even at level {ell.level:.3g}")


class EllipsoidFamily:
    """One :class:`Ellipsoid` per member of a system family, chosen by each point's member index.

    The points of a family (:class:`solvers.plant.family.PlantFamily`) end in a column holding the
    index of the member they belong to; a point is inside when it lies in its own member's
    ellipsoid (in the other coordinates).

    Parameters
    ----------
    members : sequence of Ellipsoid
        Every member's initial region, all of one dimension.
    """

    def __init__(self, members) -> None:
        members = tuple(members)
        if not members or not all(isinstance(e, Ellipsoid) for e in members):
            raise ValueError("an ellipsoid family needs one Ellipsoid per member (at least one)")
        if len({e.dim for e in members}) != 1:
            raise ValueError(f"the members' ellipsoids have dimensions {sorted({e.dim for e in members})}, not one")
        self.members = members
        self.P_all = torch.as_tensor(np.stack([e.P for e in members], axis=2), dtype=DTYPE)          # (d, d, V)
        self.center_all = torch.as_tensor(np.stack([e.center for e in members], axis=1), dtype=DTYPE)  # (d, V)
        self.level_all = torch.as_tensor([float(e.level) for e in members], dtype=DTYPE)               # (V,)

    @property
    def dim(self) -> int:
        """Dimension of a family point: the members' dimension plus the member column."""
        return self.members[0].dim + 1

    @property
    def level(self) -> float:
        """The members' common level, NaN where they differ (a member's check shrank its own)."""
        levels = {float(e.level) for e in self.members}
        return levels.pop() if len(levels) == 1 else float("nan")

    def tensors(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(P, center, level)`` of every member, shapes ``(d, d, V)``, ``(d, V)``, ``(V,)``: gathered per row
        by :meth:`rows`."""
        return self.P_all, self.center_all, self.level_all

    @staticmethod
    def rows(z, P_all, center_all, level_all):
        """Each row's own ``(P, center, level)`` as per-row tensors, and its coordinates without the member column."""
        v = torch.round(z[-1]).long()
        return z[:-1], P_all.index_select(2, v), center_all.index_select(1, v), level_all.index_select(0, v)

    def _value_level(self, z) -> tuple[torch.Tensor, torch.Tensor]:
        zz = torch.as_tensor(z, dtype=DTYPE).reshape(-1, self.dim)
        zr, P, c, lev = self.rows(list(zz.T), *self.tensors())
        return quadratic_rows([zi - c[i] for i, zi in enumerate(zr)], P), lev

    def value(self, z) -> torch.Tensor:
        """Each point's ``V(z)`` in its own member's ellipsoid, shape (batch,)."""
        return self._value_level(z)[0]

    def contains(self, z) -> np.ndarray | torch.Tensor:
        """Boolean per point: inside its own member's ellipsoid."""
        v, lev = self._value_level(z)
        inside = v <= lev
        return inside if isinstance(z, torch.Tensor) else inside.numpy()
