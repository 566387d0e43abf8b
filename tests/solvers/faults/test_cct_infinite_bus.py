"""One converter on an infinite bus: the CCT two independent ways, agreeing to 1 ms.

The plant is the seed case's aggregated WT converter alone behind its transformer, collector
and the POC-to-grid branch (a 1-port case, 2-D state [theta, w]), with a bolted fault at the
POC (E = 0 on the converter's own branch, reactive-priority currents, 2 pu/s id ramp after
clearing).  Stable clearing means: the post-fault trajectory is inside A_ini by T = 3 s after
clearing (entering only counts once the ramp has ended; A_ini is forward invariant afterwards).
T = 1 s keeps the backward image of the ellipse a curve that 1,000-odd runs resolve; over 3 s
almost all of it winds into the saturated-PLL tongue of the region (w near -wmax).

1. :func:`solvers.clearing_windows`: forward simulations of clearing at a grid of times, edges
   bracketed to 0.1 ms.
2. Geometry of the reverse-time region: the post-fault region at the clearing instant is the
   image of A_ini under the flow from t = T back to t = 0, so in 2-D its boundary is the closed
   curve of backward runs from the A_ini ellipse (:func:`solvers.reverse_time_tlroa`, staged).
   The CCT is the first crossing of that curve (refined by further backward runs until its
   points are 0.005 apart) by the fault-on trajectory mapped across the switch (every 1 ms),
   found by intersecting the two polylines.  No forward post-fault simulation is involved.
"""

import numpy as np
import pytest
import torch

from solvers import FaultScenario, PlantCase, clearing_windows, fault_scenario, reverse_time_tlroa
from solvers.plant.case import I_PK, N_WT, SEED, V_PK, Converter, Fault, Network
from solvers.faults.clearing import fault_on_trajectory

T = 1.0


def infinite_bus_case() -> PlantCase:
    s = SEED
    (rt, lt), (rc, lc), (rg, lg) = s.wt_transformer, s.collector, s.poc_to_grid
    net = Network.build([[rt / N_WT + rc + rg]], [[lt / N_WT + lc + lg]], [V_PK], [0.0], 1)
    fault_net = Network.build([[rt / N_WT + rc]], [[lt / N_WT + lc]], [0.0], [0.0], 1, "fault.network")
    wt = Converter("WT", s.kp, s.ki, s.wmax, imax=N_WT * I_PK, id=N_WT * I_PK, iq=0.0)
    fault = Fault(fault_net, np.array([0.0]), np.array([N_WT * I_PK]), np.array([0.0]),
                  np.array([N_WT * s.ramp_pu_per_s * I_PK]))
    return PlantCase("infinite-bus", 50.0, net, (wt,), fault=fault)


def _scaled(sc: FaultScenario, z: np.ndarray) -> np.ndarray:
    return z * np.array([1.0, 1.0 / sc.post_fault.wmax[0]])


def boundary_points(sc: FaultScenario, phi: np.ndarray) -> np.ndarray:
    """Backward runs from the A_ini ellipse at angle ``phi`` (t = T -> 0), scaled; NaN if unfinished."""
    ell = sc.ellipsoid
    z = ell.from_sphere(np.stack([np.cos(phi), np.sin(phi)], 1))
    res = reverse_time_tlroa(sc.post_fault, T, initial=z, ellipsoid=ell, n_samples=0)
    out = np.full((len(phi), 2), np.nan)
    out[res.boundary_index] = _scaled(sc, res.boundary)
    return out


def post_fault_states(sc: FaultScenario, tc: np.ndarray) -> np.ndarray:
    """The fault-on trajectory at clearing times ``tc`` mapped across the switch, scaled."""
    z, _ = fault_on_trajectory(sc, tc)
    return _scaled(sc, sc.to_post_fault(z, torch.as_tensor(tc)).numpy())


def crossings(a: np.ndarray, b: np.ndarray):
    """All crossings of polylines ``a`` (m, 2) and ``b`` (k, 2): segment indices and parameters."""
    p, r = a[:-1, None, :], (a[1:] - a[:-1])[:, None, :]
    q, s = b[None, :-1, :], (b[1:] - b[:-1])[None, :, :]
    den = r[..., 0] * s[..., 1] - r[..., 1] * s[..., 0]
    qp = q - p
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (qp[..., 0] * s[..., 1] - qp[..., 1] * s[..., 0]) / den
        v = (qp[..., 0] * r[..., 1] - qp[..., 1] * r[..., 0]) / den
    hit = (u >= 0) & (u <= 1) & (v >= 0) & (v <= 1) & np.isfinite(u) & np.isfinite(v)
    i, j = np.nonzero(hit)
    return i, j, u[i, j]


def first_exit(sc: FaultScenario, t_max: float, n_phi: int = 400, max_gap: float = 0.005,
               max_passes: int = 10) -> float:
    """First crossing of the reverse-time boundary curve by the mapped fault-on trajectory [s].

    The curve is refined where neighbouring points lie more than ``max_gap`` apart (scaled
    coordinates theta [rad], w / wmax), by backward runs from the midpoints on the ellipse.
    """
    phi = np.linspace(0.0, 2 * np.pi, n_phi + 1)           # closed: the last point repeats the first
    b = boundary_points(sc, phi)
    assert np.isfinite(b).all()
    for _ in range(max_passes):
        bad = np.linalg.norm(np.diff(b, axis=0), axis=1) > max_gap
        if not bad.any():
            break
        mid = 0.5 * (phi[:-1][bad] + phi[1:][bad])
        phi, b = np.concatenate([phi, mid]), np.vstack([b, boundary_points(sc, mid)])
        o = np.argsort(phi)
        phi, b = phi[o], b[o]
    assert np.linalg.norm(np.diff(b, axis=0), axis=1).max() <= max_gap
    tc = np.arange(0.0, t_max + 1e-12, 1e-3)
    a = post_fault_states(sc, tc)
    i, _, u = crossings(a, b)
    assert len(i), "the fault-on trajectory does not leave the reverse-time region"
    k = np.argmin(i + u)                                   # first crossing along the trajectory
    return float(tc[i[k]] + u[k] * (tc[i[k] + 1] - tc[i[k]]))


@pytest.fixture(scope="module")
def scenario():
    return fault_scenario(infinite_bus_case())


def test_infinite_bus_is_a_2d_fault_case(scenario):
    assert scenario.fault_on.dim == scenario.post_fault.dim == 2 and scenario.post_fault.n_stages == 2


@pytest.mark.slow
def test_cct_by_clearing_times_and_by_the_reverse_time_region_agree(scenario):
    truth = clearing_windows(scenario, 0.8, 0.05, horizon=T)
    assert truth.cct is not None and 0.3 < truth.cct < 0.8 and len(truth.windows) == 1
    geo = first_exit(scenario, 0.8)
    assert abs(geo - truth.cct) <= 1e-3, (geo, truth.cct)
