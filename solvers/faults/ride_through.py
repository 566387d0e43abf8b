"""Ride-through profiles: does the plant stay in synchronism through a grid code's voltage-against-time curve?

A grid code states a fault as the retained POC voltage against time: the dip to ``v0`` at
t = 0, held for ``duration``, then a linear recovery to the pre-fault voltage over ``recovery``
(the shape of the codes' fault-ride-through curves).  Here the plant goes through it as a
sequence of partial faults (:func:`~solvers.plant.parts.partial_fault`: the fault-on network of
the retained voltage, the WT converters' FRT currents ``iq = min(1 pu, K (1 - v))`` with
reactive priority, the STATCOMs at 1 pu): the dip, then the recovery as ``steps`` equal steps,
each at the voltage of its midpoint (theta and zeta continuous at every step, as at any
switch).  When the recovery ends the fault is cleared: the pre-fault network is back, iq steps
to ``iq_post`` and id ramps back from its last fault value (the post-fault plant of the case).

The answer is "rides through" when the post-fault trajectory settles (the ``roa`` label, within
``horizon``), and the margin is the largest scaling of the profile's times (dip and recovery
together) up to which it still rides through: the end of the window of ride-through scales that
starts at the smallest scale, the CCT rule (:func:`~solvers.faults.clearing.critical_clearing_time`)
on scales.  Every scale of a pass is one fault-on batch (per-sample switching instants) and one
post-fault batch.  A profile with no recovery is the partial fault at ``v0`` cleared after
``duration``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch

from ..ode.checks import number, positive_int, positive_number
from ..ode.integrator import integrate
from ..ode.parallel import check_executor
from ..ode.status import Status
from ..ode.system import DTYPE
from ..plant.case import PlantCase
from ..plant.family import PlantFamily, family_key, group_by_family
from ..plant.model import Stage
from ..region.ellipsoid import lyapunov_ellipsoid
from ..region.labels import ROA_HORIZON
from .clearing import CLEARING_ATOL, CLEARING_RTOL, FAULT_ON_H_MAX, Outcomes, check_seconds, critical_clearing_time
from .batch import label_post_fault
from .passes import PassStore, scan_edges, split_rows
from .scenario import (POST_FAULT_THETA_HALFWIDTH, FaultOnSystem, FaultScenario, _plant_transfer, _require_fault,
                       post_fault_system, ramp_plan, with_partial_fault)

__all__ = ["RideThroughProfile", "RideThroughResult", "ride_through", "ride_through_many", "MAX_STEPS"]

#: Most steps of a profile's recovery: each is a stage of the fault-on plant and a restart of the
#: integrator, and at 1,000 the staircase's voltage steps are at most 0.1 % of the pre-fault voltage.
MAX_STEPS = 1000


@dataclass(frozen=True)
class RideThroughProfile:
    """The retained POC voltage against time through a fault.

    Attributes
    ----------
    retained_voltage : float
        v0 [-], in [0, 1): the voltage of the dip as a fraction of the pre-fault one.
    duration : float
        How long the dip is held [s], > 0.
    recovery : float
        Length of the linear recovery to the pre-fault voltage [s], >= 0 (0: the voltage steps
        back, a fault cleared after ``duration``).
    frt_gain : float, optional
        K [-] of the WT converters' ``iq = min(1 pu, K (1 - v))``, a finite number >= 0 (0: no
        reactive current, all of Imax active; a large K is 1 pu of reactive current, as at any K
        >= 1 / (1 - v)); default the project's :data:`~solvers.plant.case.DEFAULT_FRT_GAIN`.
    steps : int
        Steps of the recovery (each at its midpoint's voltage), 1 to :data:`MAX_STEPS`.
    """

    retained_voltage: float
    duration: float
    recovery: float = 0.0
    frt_gain: float | None = None
    steps: int = 20

    def __post_init__(self) -> None:
        v = self.retained_voltage
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not 0 <= v < 1:
            raise ValueError(f"retained_voltage must be a number in [0, 1), got {v!r}")
        check_seconds(duration=self.duration)
        r = self.recovery
        if isinstance(r, bool) or not isinstance(r, (int, float, np.floating)) or not (math.isfinite(r) and r >= 0):
            raise ValueError(f"recovery must be a number >= 0 [s], got {r!r}")
        if self.frt_gain is not None and number("frt_gain [-]", self.frt_gain) < 0:
            raise ValueError(f"frt_gain [-] must not be negative (0: no reactive current), got {self.frt_gain!r}")
        if positive_int("steps", self.steps) > MAX_STEPS:
            raise ValueError(f"steps must be at most {MAX_STEPS:,} (voltage steps of {100 / MAX_STEPS:g} % of the "
                             f"pre-fault voltage at most), got {self.steps:,}")

    @property
    def end(self) -> float:
        """When the profile ends and the fault is cleared [s]."""
        return self.duration + self.recovery

    def voltages(self) -> np.ndarray:
        """The retained voltage of each fault-on stage [-]: the dip, then each recovery step's midpoint."""
        if self.recovery == 0:
            return np.array([float(self.retained_voltage)])
        v0 = float(self.retained_voltage)
        mid = (np.arange(self.steps) + 0.5) / self.steps
        return np.concatenate([[v0], v0 + (1.0 - v0) * mid])

    def switch_times(self) -> np.ndarray:
        """The start of every fault-on stage after the first [s]."""
        if self.recovery == 0:
            return np.zeros(0)
        return self.duration + self.recovery * np.arange(self.steps) / self.steps


@dataclass(frozen=True)
class RideThroughResult:
    """Whether a plant rides through a profile, and by how much.

    Attributes
    ----------
    profile : RideThroughProfile
    rides_through : bool
        At the profile as given (scale 1).
    margin : float or None
        The largest scale of the profile's times up to which every scale rides through (to
        ``tol``); 0.0 when even the smallest scale tried (``max_scale / n_scales``) does not
        (smaller ones are not tried); None when every scale up to ``max_scale`` does.
    scales, stable : ndarray
        Every scale simulated, sorted, and its outcome.
    status : Status
        The post-fault run's status at scale 1.
    n_simulations : int
        Scales simulated (each one fault-on and one post-fault run).
    """

    profile: RideThroughProfile
    rides_through: bool
    margin: float | None
    scales: np.ndarray
    stable: np.ndarray
    status: int
    n_simulations: int

    def summary(self) -> str:
        """One line: the answer and the margin."""
        p = self.profile
        what = "rides through" if self.rides_through else "loses synchronism"
        m = ("beyond the largest scale tried" if self.margin is None else f"{self.margin:.4g} x the profile's times")
        return (f"dip to {p.retained_voltage:g} for {p.duration * 1e3:g} ms, recovery over {p.recovery * 1e3:g} ms: "
                f"{what}; margin {m}")


def _plants(case: PlantCase, profile: RideThroughProfile, engine=None) -> FaultScenario:
    """The fault scenario of a profile: the staged fault-on plant, the post-fault plant, its A_ini, the clearing switch."""
    _require_fault(case)
    n = case.n
    stages = []
    starts = np.concatenate([[0.0], profile.switch_times(), [math.inf]])
    for k, v in enumerate(profile.voltages()):
        f = with_partial_fault(case, float(v), profile.frt_gain).fault
        duration = starts[k + 1] - starts[k]
        stages.append(Stage(f.network, f.id.astype(np.float64), f.iq.astype(np.float64), np.zeros(n), np.zeros(n),
                            duration))
    last = with_partial_fault(case, float(profile.voltages()[-1]), profile.frt_gain)  # id ramps back from here
    fo = FaultOnSystem(last, engine=engine, stages=stages)
    post = post_fault_system(last, theta_halfwidth=POST_FAULT_THETA_HALFWIDTH, engine=engine)
    ell = lyapunov_ellipsoid(post, level=case.level)
    return FaultScenario(fo, post, fo.z0, ell, _plant_transfer(fo, post, ramp_plan(last).impulse), name=case.name,
                         case=last)


def ride_through(case: PlantCase, profile: RideThroughProfile, **options) -> RideThroughResult:
    """Does the plant of ``case`` ride through ``profile``, and up to which scale of its times?

    :func:`ride_through_many` of one case; ``options`` as there.
    """
    return ride_through_many([case], profile, **options)[0]


def ride_through_many(cases, profile: RideThroughProfile, *, max_scale: float = 4.0, n_scales: int = 16,
                      tol: float = 1e-4, horizon: float = ROA_HORIZON, rtol: float = CLEARING_RTOL,
                      atol: float = CLEARING_ATOL, executor=None, progress=None,
                      checkpoint=None) -> list[RideThroughResult]:
    """The ride-through answer and margin of every case's plant, batched across cases and scales.

    Plants that share their structure are one :class:`~solvers.plant.family.PlantFamily` (fault-on
    and post-fault); each pass of the margin's bracketing is one fault-on batch over every case
    and scale (per-sample switching instants) and one post-fault batch.

    Parameters
    ----------
    cases : sequence of PlantCase
        Cases with a fault (their ``iq_post`` and ramp rates are used after clearing).
    profile : RideThroughProfile
    max_scale : float
        Largest scale of the profile's times tried [-].
    n_scales : int
        Scales of the first pass, ``max_scale / n_scales`` apart; every change of outcome is then
        bracketed to ``tol`` [-].
    horizon, rtol, atol, executor
        As :func:`~solvers.faults.clearing.clearing_windows`.
    progress : callable, optional
        ``progress(n)`` as post-fault runs finish.
    checkpoint : path, optional
        A directory where every finished pass is written (:class:`~solvers.faults.passes.PassStore`,
        as :func:`~solvers.faults.batch.clearing_windows_many` does); a run started again over it
        resumes where the last one stopped, with the same result.

    Returns
    -------
    list of RideThroughResult
        In the order of ``cases``.
    """
    if not isinstance(profile, RideThroughProfile):
        raise TypeError(f"profile must be a RideThroughProfile, got {type(profile).__name__}")
    max_scale = positive_number("max_scale [-]", max_scale)
    tol = positive_number("tol [-]", tol)
    (horizon,) = check_seconds(horizon=horizon)
    n_scales = positive_int("n_scales", n_scales)
    check_executor(executor)
    plants = [_plants(c, profile) for c in cases]
    grid = np.unique(np.concatenate([max_scale * np.arange(1, n_scales + 1) / n_scales, [1.0]]))
    at_one = int(np.searchsorted(grid, 1.0))
    store = None if checkpoint is None else PassStore(checkpoint, PassStore.key_of(
        plants, profile=asdict(profile), max_scale=max_scale, n_scales=n_scales, tol=tol, horizon=horizon, rtol=rtol,
        atol=atol))
    results: list[RideThroughResult | None] = [None] * len(plants)
    for g, idx in enumerate(group_by_family((family_key(sc.post_fault), family_key(sc.fault_on)) for sc in plants)):
        group = [plants[k] for k in idx]
        fam = (PlantFamily([sc.fault_on for sc in group]), PlantFamily([sc.post_fault for sc in group]))
        ell = fam[1].ellipsoid([sc.ellipsoid for sc in group])

        def simulate(scales, group=group, fam=fam, ell=ell) -> list[Outcomes]:
            return _outcomes(group, fam, ell, profile, scales, horizon=horizon, rtol=rtol, atol=atol,
                             executor=executor, progress=progress)

        first, refined = scan_edges(grid, len(group), simulate, tol, store=store, name=f"family{g:04d}")
        for k, out, (t, y, n_ref) in zip(idx, first, refined):
            results[k] = RideThroughResult(profile, bool(out.stable[at_one]), critical_clearing_time(t, y), t, y,
                                           int(out.status[at_one]), len(grid) + n_ref)
    return results


def _outcomes(group, fam, ell, profile, scales, *, horizon, rtol, atol, executor, progress) -> list[Outcomes]:
    """The outcomes of every member at its own scales (``Outcomes.t_clear``: the scales [-]): one fault-on
    batch, one post-fault batch."""
    fo, post = fam
    s = torch.as_tensor(np.concatenate([np.asarray(sc, dtype=np.float64).reshape(-1) for sc in scales]), dtype=DTYPE)
    member = torch.cat([torch.full((len(np.asarray(sc).reshape(-1)),), v) for v, sc in enumerate(scales)])
    t_clear = s * profile.end
    sw = s.unsqueeze(1) * torch.as_tensor(profile.switch_times(), dtype=DTYPE).unsqueeze(0)
    z0 = fo.points(torch.as_tensor(np.stack([sc.start for sc in group]), dtype=DTYPE)[member], member)
    sol = integrate(fo, z0, 0.0, t_clear, rtol=rtol, atol=atol, h_max=FAULT_ON_H_MAX, switch_times=sw, escape=False)
    done = sol.status == int(Status.FINISHED)
    zp = torch.full((len(s), post.dim - 1), float("nan"), dtype=DTYPE)
    for v, sc in enumerate(group):  # each member's own clearing switch
        rows = (member == v) & done
        if bool(rows.any()):
            zp[rows] = sc.to_post_fault(sol.z[rows, :-1], t_clear[rows])
    stable, status, ttr = label_post_fault(post, ell, zp, member, horizon=horizon, rtol=rtol, atol=atol,
                                           executor=executor, progress=progress)
    return [Outcomes(*part) for part in split_rows(scales, s.numpy(), stable, status, ttr, zp.numpy())]
