"""The "broken butterfly" Lorenz system: two chaotic attractors and runs that diverge (Li and Sprott 2014).

x' = sigma (y - x), y' = r x - x z - y, z' = x y - b z with sigma = 0.12, r = 0, b = -0.6; pybasin's
case: initial states in [-10, 10] x [-20, 20] x {0}, runs to 1000 s, the tail from 900 s, a run that
leaves |x|, |y|, |z| <= 200 unbounded.  The study: sigma from 0.12 to 0.18 in steps of 0.0025.
"""

import numpy as np
import torch

from solvers import ODESystem

R, B = 0.0, -0.6


def system_at(sigma: float) -> ODESystem:
    def f(t, z):
        x, y, w = z.unbind(1)
        return torch.stack([sigma * (y - x), R * x - x * w - y, x * y - B * w], 1)

    # the box sets the cells' scale; z spans the attractors (about -12 .. 9), points are drawn at z = 0
    return ODESystem(f, 3, None, [-10.0, -20.0, -20.0], [10.0, 20.0, 20.0], names=["x", "y", "z"],
                     escape=([-200.0] * 3, [200.0] * 3), name=f"Lorenz, sigma = {sigma:g}")


system = system_at(0.12)
sample_lower, sample_upper = [-10.0, -20.0, 0.0], [10.0, 20.0, 0.0]
horizon, transient = 1000.0, 900.0
known = {"chaotic attractor 1": [0.8, -3.0, 0.0], "chaotic attractor 2": [-0.8, 3.0, 0.0],
         "unbounded": [10.0, 50.0, 0.0]}
parameter = "sigma"
values = np.arange(0.12, 0.1825, 0.0025)
# DOP853 at pybasin's tolerances: 2.3-3.1 times fewer steps than DOPRI5, the same labels on pybasin's points
# (docs/attractors.md, "The integrator")
options = {"method": "dop853"}
