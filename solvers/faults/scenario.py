"""Fault scenarios: the fault-on plant, the post-fault plant, and the switch between them.

A fault runs from t = 0 (the pre-fault equilibrium) to the clearing time tc with the fault-on
network and currents of ``case.fault``; then the post-fault plant (the pre-fault network, iq
stepped back, id ramping back) takes over, with its own clock: t = 0 at the clearing instant
(docs/model.md, the seed fault).  theta and zeta are continuous at both switches.  The plant
integrates ``(theta, u)`` with ``u = kp vq + zeta``, and vq jumps with the inputs, so the PLL
frequency ``w`` jumps at both: at inception the fault starts from the pre-fault equilibrium's
angles and ``zeta = 0`` with ``w(0+) = sat(kp vq_fault(0+))`` (:attr:`FaultOnSystem.z0`), and
at clearing :class:`FaultScenario.transfer` maps a fault-on state at tc to the post-fault state
at t = 0.  Both go through the same two maps, :meth:`PlantSystem.zeta` and
:meth:`PlantSystem.z_from_zeta`.

:class:`FaultScenario` is the pair the clearing-time computations work on; it is not tied to
plants: any fault-on :class:`~solvers.ode.system.ODESystem`, post-fault system and start point
make one (by default the state is continuous at the switch).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from ..plant.case import DEFAULT_FRT_GAIN, CaseError, Fault, PlantCase, partial_fault, seed_case
from ..region.ellipsoid import Ellipsoid, lyapunov_ellipsoid
from ..plant.model import PlantSystem, Stage
from ..ode.system import DTYPE, ODESystem

__all__ = [
    "FaultOnSystem",
    "FaultScenario",
    "fault_on_system",
    "post_fault_system",
    "SYSTEMS",
    "system_from_recipe",
    "fault_scenario",
    "seed_fault_case",
    "with_partial_fault",
    "ramp_plan",
    "RampPlan",
    "POST_FAULT_THETA_HALFWIDTH",
    "FAST_RAMP_SATURATION",
]

#: Domain half-width of the post-fault angles [rad]: wider than the pre-fault 2 pi, since a
#: fault-on trajectory of the seed case winds its WT angle by more than a pole before clearing
#: still pays off (checked in tests/solvers/faults/test_scenario.py).
POST_FAULT_THETA_HALFWIDTH = 3 * math.pi


def _require_fault(case: PlantCase) -> Fault:
    if not isinstance(case, PlantCase):
        raise TypeError(f"case must be a PlantCase, got {type(case).__name__}")
    if case.fault is None:
        raise CaseError(f"fault: case {case.name!r} has no [fault] table (no fault scenario to clear)")
    return case.fault


class FaultOnSystem(PlantSystem):
    """The fault-on plant: a trajectory generator with no equilibrium of its own.

    With ``E = 0`` (a bolted fault) the fault-on plant has no synchronous equilibrium, and it
    needs none: its trajectories start where the pre-fault equilibrium crosses the inception
    switch, which is what :attr:`z0` holds here: the pre-fault angles (also the centre of the
    domain box), the PI integrators at their pre-fault value ``zeta = 0``, and so the PLL
    frequencies ``w(0+) = wmax tanh(u / wmax)`` with ``u = kp vq_fault(theta, w(0+))``
    (docs/model.md: theta and zeta are continuous at the switch, w jumps; for the seed fault
    w_WT(0+) = 0.1456 rad/s, w_STATCOM(0+) = 0.0888 rad/s).  :attr:`pre_fault_z0` keeps the
    pre-fault equilibrium.  No Jacobian is checked and :attr:`eigenvalues` is None; build no
    initial region from it.

    Parameters
    ----------
    case : PlantCase
        A case with a fault; by default the fault-on inputs are its fault's, constant (one stage).
    engine : str, optional
        :class:`~solvers.plant.model.PlantSystem`'s ``engine``.
    stages : sequence of Stage, optional
        Fault-on inputs that change during the fault (a ride-through profile's recovery,
        :mod:`solvers.faults.ride_through`) instead of ``case.fault``'s constant ones.
    """

    def __init__(self, case: PlantCase, *, engine: str | None = None, stages=None) -> None:
        f = _require_fault(case)
        self._start_theta = PlantSystem(case).z0[0::2].copy()
        n = case.n
        if stages is None:
            stages = [Stage(f.network, f.id.astype(np.float64), f.iq.astype(np.float64), np.zeros(n), np.zeros(n))]
        super().__init__(case, stages, engine=engine)
        self.name = f"{case.name} (fault-on)"
        self.pre_fault_z0 = self.z0.copy()
        th = torch.as_tensor(self._start_theta, dtype=DTYPE).reshape(1, n)
        self.z0 = self.z_from_zeta(th, torch.zeros_like(th), t=0.0, stage=0).numpy()[0]

    def _solve_equilibrium(self, tol: float = 1e-10, max_iter: int = 50) -> np.ndarray:
        return self._start_theta

    def _check_hurwitz(self) -> None:
        self.eigenvalues = None

    def describe(self) -> dict:
        return {**super().describe(), "kind": "FaultOnSystem"}


def fault_on_system(case: PlantCase, *, engine: str | None = None) -> FaultOnSystem:
    """The fault-on plant of ``case.fault`` (constant fault-on network and currents).

    Parameters
    ----------
    case : PlantCase
        A case with a ``[fault]`` table.
    engine : str, optional
        :class:`~solvers.plant.model.PlantSystem`'s ``engine``.

    Returns
    -------
    FaultOnSystem
        Its :attr:`~FaultOnSystem.z0` is the pre-fault equilibrium, the start of every fault.
    """
    return FaultOnSystem(case, engine=engine)


#: An id ramp is taken as its limit (:func:`ramp_plan`) where it alone could drive another PLL this
#: many times past its frequency limit, ``kp_k |L_kj| |dId_j/dt| >= 10 wmax_k`` (k != j): w can
#: then come within 4e-9 of wmax during the ramp, where a point no longer resolves u, and the
#: ramp is shorter than ``kp_k |L_kj| |dId_j| / (10 wmax_k)`` (36 us for the seed WT, above
#: 7.9e9 A/s), during which an angle moves by at most 1.2 mrad.
FAST_RAMP_SATURATION = 10.0


@dataclass(frozen=True)
class RampPlan:
    """How the id references return after clearing (:func:`ramp_plan`).

    Attributes
    ----------
    start, target : ndarray, shape (n,)
        id at clearing (the fault value) and at the operating point [A peak].
    duration : ndarray, shape (n,)
        Length of each integrated ramp [s] (0 for a step or a ramp taken as its limit).
    rate : ndarray, shape (n,)
        Signed rate of each integrated ramp [A/s].
    impulse : ndarray, shape (n,)
        The change ``target - start`` of each ramp taken as its limit [A peak] (0 elsewhere).
    """

    start: np.ndarray
    target: np.ndarray
    duration: np.ndarray
    rate: np.ndarray
    impulse: np.ndarray


def ramp_plan(case: PlantCase) -> RampPlan:
    """The post-fault id ramps of ``case.fault``: which are integrated and which are taken as their limit.

    A ramp of rate ``r`` changes the terminal voltages by ``L dI/dt``; as ``r`` grows its duration
    shrinks as ``1/r`` while the PI integrators still gain ``ki * integral of vq dt``, whose ramp
    part tends to ``ki_k sum_j L_kj dI_j sin(theta_j - theta_k)`` (the q-part of ``L dI e^{j(theta_j -
    theta_k)}``); every other term vanishes with the duration.  So a ramp faster than
    :data:`FAST_RAMP_SATURATION` allows is taken as that limit: a step of id at clearing with
    that jump of zeta (:meth:`FaultScenario.transfer`), theta continuous.  A step
    (``ramp_rate = 0``) is the ideal switch of docs/model.md: theta and zeta continuous.
    """
    f = _require_fault(case)
    n = case.n
    target = np.array([c.id for c in case.converters], dtype=np.float64)
    start = f.id.astype(np.float64)
    L = np.abs(case.network.L)
    # an id ramp acts on the other ports' q-voltages only (the own port's is L_jj dId_j sin 0 = 0)
    reach = np.array([max((c.kp * L[k, j] / c.wmax for k, c in enumerate(case.converters) if k != j), default=0.0)
                      for j in range(n)])
    duration, rate, impulse = np.zeros(n), np.zeros(n), np.zeros(n)
    for j in range(n):
        gap = target[j] - start[j]
        if gap == 0 or f.ramp_rate[j] <= 0:
            continue
        if reach[j] * f.ramp_rate[j] >= FAST_RAMP_SATURATION:
            impulse[j] = gap
        else:
            duration[j] = abs(gap) / f.ramp_rate[j]
            rate[j] = math.copysign(f.ramp_rate[j], gap)
    return RampPlan(start, target, duration, rate, impulse)


def post_fault_system(case: PlantCase, *, theta_halfwidth: float | None = None,
                      engine: str | None = None) -> PlantSystem:
    """The post-fault plant, t = 0 at the clearing instant (docs/model.md, the seed fault).

    The network is the pre-fault one; iq steps to ``fault.iq_post`` at once and each id moves from
    its fault value to its operating value at ``fault.ramp_rate``.  One stage per ramp segment,
    ending with the constant operating point.  A ramp too fast to integrate is taken as its
    limit (:func:`ramp_plan`): id is at its operating value from t = 0 here, and the jump of zeta
    belongs to the clearing switch (:func:`fault_scenario`).

    Parameters
    ----------
    case : PlantCase
        A case with a fault.
    theta_halfwidth : float, optional
        Domain half-width of the angles [rad] (default: the case's ``theta_halfwidth``).  Use
        :data:`POST_FAULT_THETA_HALFWIDTH` (or :func:`fault_scenario`'s post-fault system) where
        the domain must hold the states fault-on trajectories reach.
    engine : str, optional
        :class:`~solvers.plant.model.PlantSystem`'s ``engine``.
    """
    f = _require_fault(case)
    if theta_halfwidth is not None:
        case = case.with_(theta_halfwidth=float(theta_halfwidth))
    n = case.n
    plan = ramp_plan(case)
    target, ends, rate = plan.target, plan.duration, plan.rate
    start = np.where(ends > 0, plan.start, target)
    cuts = sorted({float(e) for e in ends if e > 0})
    stages = []
    t_prev = 0.0
    for cut in cuts:
        did = np.where(ends > t_prev, rate, 0.0)
        id_now = np.where(ends > t_prev, start + rate * t_prev, target)
        stages.append(Stage(case.network, id_now, f.iq_post.copy(), did, np.zeros(n), cut - t_prev))
        t_prev = cut
    stages.append(Stage(case.network, target.copy(), f.iq_post.copy(), np.zeros(n), np.zeros(n)))
    plant = PlantSystem(case, stages, engine=engine)
    plant.recipe = {"system": "post-fault", "case": case.to_dict()}
    return plant


#: The systems of a case a plant recipe names (:attr:`PlantSystem.recipe`, ``--system``), the first the default.
SYSTEMS = ("pre-fault", "post-fault")


def system_from_recipe(recipe: dict, case: PlantCase | None = None, *, engine: str | None = None) -> PlantSystem:
    """The plant a recipe (:attr:`PlantSystem.recipe`, as a saved model records it) builds.

    Parameters
    ----------
    recipe : dict
        ``{"system": "pre-fault" | "post-fault", "case": dict}``: which system of which case
        (:meth:`PlantCase.to_dict`, its analysis settings included).
    case : PlantCase, optional
        Build the recipe's system of this case instead of the recorded one, with the recorded
        angle half-width of the post-fault domain [rad] (what ``--case`` does).
    engine : str, optional
        :class:`~solvers.plant.model.PlantSystem`'s ``engine``.

    Raises
    ------
    CaseError
        If the recipe is malformed, names another system, or its case is invalid.
    """
    if not isinstance(recipe, dict) or recipe.get("system") not in SYSTEMS or not isinstance(recipe.get("case"), dict):
        raise CaseError(f"a plant recipe must be {{'system': one of {SYSTEMS}, 'case': a case table}}, got {recipe!r}")
    recorded = PlantCase.from_dict(recipe["case"], source="the recipe's case")
    plant_case = recorded if case is None else case
    if recipe["system"] == "pre-fault":
        return PlantSystem(plant_case, engine=engine)
    return post_fault_system(plant_case, theta_halfwidth=recorded.theta_halfwidth, engine=engine)


def settle_time(system: ODESystem) -> float:
    """When the inputs of a (staged) system become constant [s]: the last switching instant, or 0."""
    st = tuple(getattr(system, "switch_times", ()))
    return float(st[-1]) if st else 0.0


@dataclass
class FaultScenario:
    """A fault as a pair of systems: fault-on from ``start`` to tc, then post-fault from t = 0.

    Attributes
    ----------
    fault_on : ODESystem
        Dynamics while the fault is on (its clock starts at the fault).
    post_fault : ODESystem
        Dynamics after clearing (its clock starts at the clearing instant; may be staged).
    start : ndarray, shape (dim,)
        State at fault inception, analysis coordinates (default ``fault_on.z0``).
    ellipsoid : Ellipsoid
        The post-fault initial region A_ini (default ``lyapunov_ellipsoid(post_fault)``).
    transfer : callable, optional
        ``transfer(z, tc) -> z_post``: fault-on states at the clearing times tc (torch
        ``(batch, dim)`` and ``(batch,)`` [s]) to post-fault states at t = 0.  None: the state
        is continuous in analysis coordinates.
    name : str
    """

    fault_on: ODESystem
    post_fault: ODESystem
    start: np.ndarray | None = None
    ellipsoid: Ellipsoid | None = None
    transfer: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None
    name: str = "fault"
    case: PlantCase | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        for nm in ("fault_on", "post_fault"):
            if not isinstance(getattr(self, nm), ODESystem):
                raise TypeError(f"{nm} must be an ODESystem, got {type(getattr(self, nm)).__name__}")
        if self.fault_on.dim != self.post_fault.dim:
            raise ValueError(f"fault_on has dim {self.fault_on.dim}, post_fault has dim {self.post_fault.dim}")
        start = self.fault_on.z0 if self.start is None else self.start
        self.start = self.fault_on.check_z(start, "start").numpy()[0]
        if self.ellipsoid is None:
            self.ellipsoid = lyapunov_ellipsoid(self.post_fault)

    @property
    def settle_time(self) -> float:
        """Time after clearing at which the post-fault inputs become constant [s]."""
        return settle_time(self.post_fault)

    def to_post_fault(self, z: torch.Tensor, tc) -> torch.Tensor:
        """Post-fault states at t = 0 from fault-on states at clearing times ``tc`` [s]."""
        zz = torch.as_tensor(z, dtype=DTYPE)
        tt = torch.as_tensor(tc, dtype=DTYPE).reshape(-1).expand(zz.shape[0])
        if self.transfer is None:
            return zz.clone()
        return self.transfer(zz, tt)


def _plant_transfer(fault_on: FaultOnSystem, post: PlantSystem, impulse: np.ndarray):
    """theta and zeta continuous at clearing (zeta plus the limit of the ramps too fast to integrate)."""
    jumps = [(k, j, post.ki[k] * float(post.stages[0].network.L[k, j]) * float(impulse[j]))
             for k in range(post.n) for j in range(post.n) if impulse[j] != 0 and post.stages[0].network.L[k, j] != 0]

    def transfer(z: torch.Tensor, tc: torch.Tensor) -> torch.Tensor:
        ok = fault_on.is_state(z)
        out = torch.full_like(z, float("nan"))
        if bool(ok.any()):
            zo = z[ok]
            zeta = fault_on.zeta(zo, t=tc[ok], stage=fault_on.n_stages - 1)  # cleared in the fault's last stage
            th = zo[:, 0::2]
            for k, j, c in jumps:
                zeta[:, k] += c * torch.sin(th[:, j] - th[:, k])
            out[ok] = post.z_from_zeta(th, zeta, t=0.0, stage=0)
        return out if z.shape[0] else z.clone()

    return transfer


def fault_scenario(case: PlantCase, *, theta_halfwidth: float | None = POST_FAULT_THETA_HALFWIDTH,
                   ellipsoid: Ellipsoid | None = None, engine: str | None = None) -> FaultScenario:
    """The fault scenario of a plant case: fault-on plant, post-fault plant, A_ini, the switch.

    Parameters
    ----------
    case : PlantCase
        A case with a ``[fault]`` table.
    theta_halfwidth : float, optional
        Post-fault domain half-width of the angles [rad] (default
        :data:`POST_FAULT_THETA_HALFWIDTH`; None: the case's own).
    ellipsoid : Ellipsoid, optional
        A_ini of the post-fault plant (default ``lyapunov_ellipsoid(post, level=case.level)``).
    engine : str, optional
        The engine of both plants (:class:`~solvers.plant.model.PlantSystem`; default ``WPP_ROA_RHS``,
        else "fused").
    """
    fo = fault_on_system(case, engine=engine)
    post = post_fault_system(case, theta_halfwidth=theta_halfwidth, engine=engine)
    ell = ellipsoid if ellipsoid is not None else lyapunov_ellipsoid(post, level=case.level)
    transfer = _plant_transfer(fo, post, ramp_plan(case).impulse)
    return FaultScenario(fo, post, fo.z0.copy(), ell, transfer, name=case.name, case=case)


def with_partial_fault(case: PlantCase, retained_voltage: float = 0.0, frt_gain: float | None = None) -> PlantCase:
    """A copy of ``case`` whose fault is the partial fault (v, K), keeping iq_post and ramp rates.

    Parameters
    ----------
    case : PlantCase
        A case with a fault.
    retained_voltage : float
        v [-], in [0, 1).
    frt_gain : float, optional
        K [-], >= 0 (default :data:`solvers.plant.case.DEFAULT_FRT_GAIN`).
    """
    f = _require_fault(case)
    net, i_d, i_q = partial_fault(case.network, case.converters, retained_voltage, frt_gain)
    nf = Fault(net, i_d, i_q, f.iq_post.copy(), f.ramp_rate.copy(), retained_voltage=float(retained_voltage),
               frt_gain=DEFAULT_FRT_GAIN if frt_gain is None else float(frt_gain), derived=("network", "id", "iq"))
    return case.with_(fault=nf)


def seed_fault_case(retained_voltage: float | None = None, frt_gain: float | None = None) -> PlantCase:
    """The seed case with its fault (docs/model.md), or with a partial fault of the same plant.

    :func:`solvers.seed_case` already carries the seed fault (bolted, reactive priority, 2 pu/s
    id ramp); this returns it unchanged when neither argument is given.

    Parameters
    ----------
    retained_voltage : float, optional
        v [-], in [0, 1): the fault-on port voltages are v times the pre-fault ones.
    frt_gain : float, optional
        K [-] of ``iq = min(1 pu, K (1 - v))`` for the WT converter.
    """
    case = seed_case()
    if retained_voltage is None and frt_gain is None:
        return case
    return with_partial_fault(case, 0.0 if retained_voltage is None else retained_voltage, frt_gain)
