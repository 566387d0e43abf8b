"""Many plants of one structure as one system: per-sample parameters in one batched run.

A study asks the same question of many operating points and controller settings (PLL gains,
currents, grid strength, fault data).  Each is a :class:`~solvers.plant.model.PlantSystem` of its
own; :class:`PlantFamily` runs them together.  Its points carry, after the member's own
coordinates, the index of the member they belong to::

    z = [theta_1, w_1, ..., theta_n, w_n, member]

The member column is a parameter of each sample, not a coordinate
(:attr:`~solvers.ode.system.ODESystem.n_parameters`): the integrator integrates the plant's
``2n`` states alone and passes each row's member to the right-hand side and the switch map; its
working set and compaction carry it with the row, and events and every output point (dense output
too) carry it again.  A sample of member ``v`` takes the steps a run of member ``v`` alone takes,
up to round-off in its coefficients (tests/solvers/plant/test_family.py: the same step counts,
states within 1e-10).  Each right-hand side gathers its rows' coefficients of the fused form
(:mod:`solvers.plant.fused`, built once per member) by a code per row, member times the number of
stages plus stage; switches and the label events gather their per-member numbers the same way.

The members share what the integrator shares across a batch: the number of converters, the grid
frequency, the PLL limits ``wmax``, and the stages' switching instants.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

from ..ode.events import Event
from ..ode.status import Outcome
from ..ode.system import DTYPE, ODESystem, as_batch
from ..region.ellipsoid import EllipsoidFamily
from .equations import PlantEquations, stage_rows
from .fused import FusedPlantRHS
from .model import PlantSystem, _slipped_rows, _unreachable_rows

__all__ = ["PlantFamily", "family_key", "group_by_family"]


def family_key(system: PlantSystem) -> tuple:
    """What members of one family share (:meth:`PlantFamily._check_member`): converters, frequency, PLL
    limits and switching instants."""
    return (system.n, system.w0, tuple(system.wmax), system.n_stages, tuple(system.switch_times))


def group_by_family(keys) -> list[list[int]]:
    """Indices grouped by equal keys (each a tuple of :func:`family_key` s and anything else that must
    agree), in first-seen order."""
    groups: dict[tuple, list[int]] = {}
    for k, key in enumerate(keys):
        groups.setdefault(key, []).append(k)
    return list(groups.values())


class _FamilyRHS(FusedPlantRHS):
    """The fused right-hand side with every row's coefficients those of its member.

    Stage ``k`` of member ``v`` is block ``v K + k`` of the stacked coefficients (and of their
    ramp rates).  Varying a few of a plant's numbers moves these blocks within a space of low
    rank R (varying the PLL gains of every converter together: R = 2 for the loop's right-hand side, 1
    for its matrix), so they are written as
    ``C_code = sum_r alpha[code, r] B_r`` (a singular value decomposition of the blocks, columns
    scaled to their largest entry, terms down to 1e-14 of the largest kept): one matrix product of
    the R bases with the features, then R scaled sums per row.  Where R is large, each row's block
    is gathered and multiplied on its own (``bmm``).
    """

    #: Relative size below which a singular value of the scaled blocks counts as zero.
    RANK_TOL = 1e-14
    #: The low-rank form is used where the rank is at most this share of the product's features
    #: (beyond, the R products cost more than gathering each row's block).
    MAX_RANK_SHARE = 1.0

    def __init__(self, family: "PlantFamily") -> None:
        super().__init__(family.members[0])  # what the members share (sizes, wmax, the solve); member 0's blocks
        parts = [self, *(FusedPlantRHS(m) for m in family.members[1:])]
        self.low_rank = family.low_rank
        self.ramps = any(q.ramps for q in parts)
        self.dominant = all(q.dominant for q in parts)
        self.t_refs = torch.cat([q.t_ref for q in parts])                         # (V K,)
        self.products = [self._product(parts, i) for i in range(len(self.PRODUCTS))]

    def _product(self, parts: list[FusedPlantRHS], i: int) -> dict:
        """Product ``i``'s per-row coefficients: the low-rank form where it is exact, else the stacked blocks."""
        K, p, m1 = self.K, self.p[i], self.C0T[i].shape[1]
        blocks = np.concatenate([np.stack([q.C0T[i].numpy().reshape(K, p * m1) for q in parts]),
                                 np.stack([q.C1T[i].numpy().reshape(K, p * m1) for q in parts])], axis=2)
        blocks = blocks.reshape(len(parts) * K, 2 * p * m1)                       # (V K, both blocks)
        # a stage without ramps has exactly none: its time since the stage's start is masked out, so that the
        # reconstruction's round-off in the ramp coefficients cannot grow with time
        out = {"ramp_mask": torch.as_tensor((blocks[:, p * m1:] != 0).any(axis=1), dtype=DTYPE)}  # (V K,)
        scale = np.abs(blocks).max(axis=0)
        scale[scale == 0] = 1.0
        rows = np.abs(blocks / scale).max(axis=1)  # each block to its own size: its error is relative to itself
        rows[rows == 0] = 1.0
        U, S, Vt = np.linalg.svd(blocks / scale / rows[:, None], full_matrices=False)
        R = int((S > S[0] * self.RANK_TOL).sum()) if S.size and S[0] > 0 else 0
        out["rank"] = R
        if self.low_rank and 0 < R <= self.MAX_RANK_SHARE * m1:
            basis = (Vt[:R] * S[:R, None]) * scale                                 # (R, 2 p m1)
            out["alpha"] = torch.as_tensor((U[:, :R] * rows[:, None]).T.copy(), dtype=DTYPE)  # (R, V K)
            out["B0"] = torch.as_tensor(basis[:, : p * m1].reshape(R * p, m1), dtype=DTYPE)
            out["B1"] = torch.as_tensor(basis[:, p * m1:].reshape(R * p, m1), dtype=DTYPE)
        else:
            out["alpha"] = None
            out["C0"] = torch.as_tensor(blocks[:, : p * m1].reshape(-1, p, m1), dtype=DTYPE)
            out["C1"] = torch.as_tensor(blocks[:, p * m1:].reshape(-1, p, m1), dtype=DTYPE)
        return out

    def _combinations(self, t, F, code, i: int) -> torch.Tensor:
        pr, p = self.products[i], self.p[i]
        dt = None
        if self.ramps:
            dt = (t - self.t_refs.index_select(0, code)) * pr["ramp_mask"].index_select(0, code)
        if pr["alpha"] is None:
            Ft = F.T.unsqueeze(2)                                       # (batch, m + 1, 1)
            G = torch.bmm(pr["C0"].index_select(0, code), Ft).squeeze(2)  # (batch, p)
            if dt is not None:
                G = G + dt.reshape(-1, 1) * torch.bmm(pr["C1"].index_select(0, code), Ft).squeeze(2)
            return G.T.contiguous()
        H = torch.mm(pr["B0"], F)                                       # (R p, batch)
        if dt is not None:
            H = H.addcmul_(dt, torch.mm(pr["B1"], F))
        a = pr["alpha"].index_select(1, code)                           # (R, batch)
        G = H[:p] * a[0]
        for r in range(1, pr["rank"]):
            G.addcmul_(H[r * p:(r + 1) * p], a[r])
        return G


def _family_unreachable(t, z, stage, th0_all, r_all, wmax, T):
    """The *unreachable* label event on a family's rows: each row with its member's angles and reach."""
    v = torch.round(z[-1]).long()
    return _unreachable_rows(t, z[:-1], stage, th0_all.index_select(1, v), r_all.index_select(1, v), wmax, T)


def _family_slipped(t, z, stage, th0_all, P_all, center_all, level_all, last):
    """The *pole slip* label event on a family's rows: each row in its member's shifted ellipsoid."""
    v = torch.round(z[-1]).long()
    zr, P, center, level = EllipsoidFamily.rows(z, P_all, center_all, level_all)
    return _slipped_rows(t, zr, stage, th0_all.index_select(1, v), P, center, level, last)


class PlantFamily(ODESystem):
    """Plant systems of one structure as one :class:`~solvers.ode.system.ODESystem` (module docstring).

    Parameters
    ----------
    members : sequence of PlantSystem
        The plants, each built as usual (its own case, stages, equilibrium).  They must share the
        number of converters, the frequency, every converter's ``wmax`` and the switching instants.
    low_rank : bool
        Write the members' coefficients in their low-rank form where it is exact and cheaper
        (``_FamilyRHS``); False gathers each row's block and multiplies it on its own, the form
        ``benchmarks/bench_study.py`` compares it with.  The same trajectories either way.

    Attributes
    ----------
    members : tuple of PlantSystem
    n_members : int
    equations : PlantEquations
        The members' equations with every member's stages as columns (member ``v``, stage ``k``:
        column ``v K + k``).

    Notes
    -----
    A family holds its members and is none of them: its coordinates, their checks and the
    integration state are member 0's (the same for every member), its inputs every member's.
    It has no single equilibrium: :attr:`z0` is member 0's (with member index 0), and the
    domain box spans every member's.  Its initial region is an
    :class:`~solvers.region.ellipsoid.EllipsoidFamily` (:meth:`ellipsoid`), which
    :func:`~solvers.region.labels.label_details` takes as it takes one ellipsoid.  It always runs
    the fused right-hand side, eagerly.
    """

    watch_orbits = False
    n_parameters = 1

    def __init__(self, members: Sequence[PlantSystem], *, low_rank: bool = True) -> None:
        members = tuple(members)
        if not isinstance(low_rank, bool):
            raise TypeError(f"low_rank must be True or False, got {low_rank!r}")
        self.low_rank = low_rank
        if not members:
            raise ValueError("a plant family needs at least one member")
        for k, m in enumerate(members):
            if not isinstance(m, PlantSystem):
                raise TypeError(f"member {k}: a family's members are PlantSystems, got {type(m).__name__}")
        m0 = members[0]
        for k, m in enumerate(members[1:], 1):
            self._check_member(k, m, m0)
        V = len(members)
        self.members, self.n_members = members, V
        self.n, self.w0, self.wmax = m0.n, m0.w0, list(m0.wmax)
        self.n_stages, self.switch_times = m0.n_stages, m0.switch_times
        self.equations = PlantEquations(m0.n, m0.w0, m0.wmax, [c for m in members for c in m.equations.columns],
                                        per_row=True)
        # the member column's box: half an index either side, so that a family of one has a box of full dimension
        lower = np.append(np.min([m.lower for m in members], axis=0), -0.5)
        upper = np.append(np.max([m.upper for m in members], axis=0), V - 0.5)
        esc = (np.append(np.min([m.escape_lower for m in members], axis=0), -np.inf),
               np.append(np.max([m.escape_upper for m in members], axis=0), np.inf))
        self.name = f"{V} members like {m0.name}"
        self.periodic = dict(m0.periodic)
        self._rhs_fn = None
        self._describe = None
        self._set_geometry(2 * m0.n + 1, np.append(m0.z0, 0.0), lower, upper, m0.names + ("member",),
                           m0.units + ("1",), esc)

    @staticmethod
    def _check_member(k: int, m: PlantSystem, m0: PlantSystem) -> None:
        if m.n != m0.n:
            raise ValueError(f"member {k} has {m.n} converters, member 0 has {m0.n}: a family shares its structure")
        if m.w0 != m0.w0:
            raise ValueError(f"member {k} runs at {m.w0 / (2 * math.pi):g} Hz, member 0 at "
                             f"{m0.w0 / (2 * math.pi):g} Hz: a family shares its frequency")
        if list(m.wmax) != list(m0.wmax):
            raise ValueError(f"member {k} has wmax = {list(m.wmax)} rad/s, member 0 {list(m0.wmax)}: a family shares "
                             "its PLL limits")
        if m.n_stages != m0.n_stages or not np.array_equal(m.switch_times, m0.switch_times):
            raise ValueError(f"member {k} switches at {list(m.switch_times)} s, member 0 at {list(m0.switch_times)} "
                             "s: a family's members share their switching instants (group members by their ramps)")

    # ------------------------------------------------------------------ points
    def points(self, z, member) -> torch.Tensor:
        """Family points from members' points ``z`` ``(batch, 2n)`` and member indices (an int or ``(batch,)``)."""
        zz = torch.as_tensor(z, dtype=DTYPE).reshape(-1, self.dim - 1)
        v = torch.as_tensor(member, dtype=DTYPE).reshape(-1).expand(zz.shape[0])
        return torch.cat([zz, v.unsqueeze(1)], dim=1)

    def member_of(self, z: torch.Tensor) -> torch.Tensor:
        """The member index of each point, ``(batch,)`` int64."""
        return torch.round(z[:, -1]).long()

    def check_z(self, z, name: str = "z") -> torch.Tensor:
        zz = as_batch(z, self.dim, name)
        v = zz[:, -1]
        bad = (v != torch.round(v)) | (v < 0) | (v > self.n_members - 1)
        if bool(bad.any()):
            i = int(torch.nonzero(bad)[0])
            raise ValueError(f"{name}[{i}]: member {float(v[i]):g} is not an index 0..{self.n_members - 1} of this "
                             "family")
        self.members[0].check_z(zz[:, :-1], name)
        return zz

    def is_state(self, z: torch.Tensor) -> torch.Tensor:
        v = z[:, -1]
        ok = (v == torch.round(v)) & (v >= 0) & (v <= self.n_members - 1)
        return ok & self.members[0].is_state(z[:, :-1])

    @property
    def state_dim(self) -> int:
        """The integration state's dimension: the members' ``2n`` (the member column is a parameter)."""
        return self.dim - 1

    def to_state(self, z: torch.Tensor, t=None, stage=None) -> torch.Tensor:
        """The integration state of the coordinates ``z`` ``(batch, 2n)`` (a point without its member column)."""
        return self.members[0].to_state(z)

    def to_z(self, x: torch.Tensor, t=None, stage=None) -> torch.Tensor:
        """The coordinates ``(batch, 2n)`` of the integration state ``x``."""
        return self.members[0].to_z(x)

    def to_z_tangent(self, x: torch.Tensor, dx: torch.Tensor, t=None, stage=None) -> torch.Tensor:
        return self.members[0].to_z_tangent(x, dx)

    def _code(self, z: torch.Tensor, stage) -> torch.Tensor:
        """Column of the stacked table for each point of ``z`` (member column last) in ``stage``."""
        return self._member_code(z[:, -1:], stage)

    def _member_code(self, params: torch.Tensor, stage) -> torch.Tensor:
        """Column of the stacked table for each row of member column ``params`` ``(batch, 1)`` in ``stage``: its
        member times the number of stages plus its stage."""
        v = torch.round(params[:, 0]).long()
        return v * self.n_stages + torch.as_tensor(stage, dtype=torch.long).expand(params.shape[0])

    def _check_stage(self, stage):
        """A stage argument of the public maps, refused outside ``0 .. n_stages - 1`` (another member's inputs);
        None passes (the map's default)."""
        if stage is None:
            return None
        st = torch.as_tensor(stage, dtype=torch.long)
        if bool(((st < 0) | (st >= self.n_stages)).any()):
            raise ValueError(f"stage must lie in 0..{self.n_stages - 1}, got {stage!r}")
        return stage

    # ------------------------------------------------------------------ the integrator's view
    @property
    def engine_rhs(self):
        """The family's right-hand side ``f(t, x, code)``: the fused form with each row's coefficients those of
        its table column ``code`` (:meth:`_member_code`)."""
        if self._rhs_fn is None:
            self._rhs_fn = _FamilyRHS(self)
        return self._rhs_fn

    def rhs(self, t: torch.Tensor, x: torch.Tensor, stage: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
        """The members' right-hand sides on the integration states ``x`` ``(batch, 2n)``, each row with the
        coefficients of its member ``params[:, 0]``."""
        return self.engine_rhs(t, x, self._member_code(params, stage))

    def jump(self, x: torch.Tensor, t: torch.Tensor, old: torch.Tensor, new: torch.Tensor,
             params: torch.Tensor) -> torch.Tensor:
        """Across a switch, each row with its member's (``params[:, 0]``) inputs: theta and zeta = u - kp vq are
        continuous."""
        return self.equations.jump(x, t, self._member_code(params, old), self._member_code(params, new))

    # ------------------------------------------------------------------ switch maps
    def zeta(self, z, t=0.0, stage=None) -> torch.Tensor:
        """Each point's PI integrator states with its member's inputs [rad/s], ``(batch, n)``."""
        zz = self.check_z(z)
        tt, st = stage_rows(zz.shape[0], t, self._check_stage(stage), self.n_stages)
        cols = self.to_state(zz[:, :-1]).T.contiguous()
        n = self.n
        return torch.stack(self.equations.zeta(cols[:n], list(cols[n:]), tt, self._code(zz, st)), dim=1)

    def z_from_zeta(self, theta, zeta, t=0.0, stage=None, *, member=0) -> torch.Tensor:
        """Family points with angles ``theta`` [rad] and PI integrators ``zeta`` [rad/s] of members ``member``."""
        th = torch.as_tensor(theta, dtype=DTYPE).reshape(-1, self.n)
        ze = torch.as_tensor(zeta, dtype=DTYPE).reshape(-1, self.n)
        if th.shape != ze.shape:
            raise ValueError(f"theta has shape {tuple(th.shape)}, zeta {tuple(ze.shape)}")
        tt, st = stage_rows(th.shape[0], t, self._check_stage(stage), self.n_stages)
        v = torch.as_tensor(member, dtype=torch.long).reshape(-1).expand(th.shape[0])
        if bool(((v < 0) | (v >= self.n_members)).any()):
            raise ValueError(f"member must lie in 0..{self.n_members - 1}, got {member!r}")
        thc = th.T.contiguous()
        u = self.equations.u_of_zeta(thc, list(ze.T.contiguous()), tt, v * self.n_stages + st)
        return self.points(self.members[0].to_z(torch.stack(list(thc) + u, dim=1)), v)

    def vq(self, z, t=0.0, stage: int | None = None) -> torch.Tensor:
        """Each point's q-axis voltages with its member's inputs [V peak], ``(batch, n)`` (stage default: the last)."""
        zz = self.check_z(z)
        tt, st = stage_rows(zz.shape[0], t, self._check_stage(stage), self.n_stages)
        th, w = zz[:, 0:-1:2].T.contiguous(), list(zz[:, 1:-1:2].T.contiguous())
        cols = self.equations.vq(th, w, tt, self._code(zz, st))
        return torch.stack([c if isinstance(c, torch.Tensor) else torch.full_like(tt, c) for c in cols], 1)

    # ------------------------------------------------------------------ labels
    def jacobian(self, z=None) -> np.ndarray:
        """Refused: a family has no single equilibrium (its member column would add a zero eigenvalue)."""
        raise ValueError(f"{self.name}: a plant family has no single equilibrium or Jacobian; its initial region is "
                         "PlantFamily.ellipsoid() (give it to label_details as ellipsoid=...), a member's Jacobian "
                         "is PlantFamily.members[k].jacobian()")

    def ellipsoid(self, ellipsoids=None) -> EllipsoidFamily:
        """The family's initial region: every member's ellipsoid (default: each member's own Lyapunov ellipsoid
        at its case's level)."""
        if ellipsoids is None:
            from ..region.ellipsoid import lyapunov_ellipsoid

            ellipsoids = [lyapunov_ellipsoid(m, level=m.case.level) for m in self.members]
        return EllipsoidFamily(ellipsoids)

    def label_events(self, ellipsoid, horizon: float) -> tuple:
        """The members' two exact early exits (:meth:`PlantSystem.label_events`), each row with its own member's
        numbers."""
        if not isinstance(ellipsoid, EllipsoidFamily) or len(ellipsoid.members) != self.n_members:
            raise ValueError(f"a family of {self.n_members} members labels with an EllipsoidFamily of as many "
                             "ellipsoids (PlantFamily.ellipsoid)")
        T = torch.tensor(float(horizon), dtype=DTYPE)
        th0 = torch.as_tensor(np.stack([m.z0[0::2] for m in self.members], axis=1), dtype=DTYPE)  # (n, V)
        r = np.stack([np.sqrt(e.level * np.diag(np.linalg.inv(e.P)))[0::2] for e in ellipsoid.members], axis=1)
        last, wmax = self.n_stages - 1, torch.tensor(self.wmax, dtype=DTYPE)
        return (
            Event("cannot reach the initial region within the horizon",
                  rows=(_family_unreachable, (th0, torch.as_tensor(r, dtype=DTYPE), wmax, T)),
                  outcome=Outcome.UNREACHABLE),
            Event("settled at another pole (pole slip)",
                  rows=(_family_slipped, (th0, *ellipsoid.tensors(), last)), outcome=Outcome.POLE_SLIP),
        )

    def describe(self) -> dict:
        if self._describe is None:
            self._describe = {"kind": "PlantFamily", "members": [m.describe() for m in self.members]}
        return self._describe

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_rhs_fn": None}
