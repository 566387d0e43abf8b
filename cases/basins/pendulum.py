"""The damped driven pendulum: a resting state and a rotating orbit (Menck et al. 2013).

theta'' = -alpha theta' + T - K sin(theta), alpha = 0.1, T = 0.5, K = 1; the angle periodic.
pybasin's case: theta in theta* +- pi, omega in [-10, 10], runs to 1000 s, the tail from 950 s.
"""

import math

import torch

ALPHA, T, K = 0.1, 0.5, 1.0
THETA = math.asin(T / K)


def f(t, z):
    return torch.stack([z[:, 1], -ALPHA * z[:, 1] + T - K * torch.sin(z[:, 0])], 1)


name = "damped driven pendulum"
lower, upper = [THETA - math.pi, -10.0], [THETA + math.pi, 10.0]
names, units = ["theta", "omega"], ["rad", "rad/s"]
periodic = {0: 2 * math.pi}
horizon, transient = 1000.0, 950.0
known = {"FP": [0.4, 0.0], "LC": [2.7, 0.0]}
# the basin surrogate reads each input also at 5 octaves of Fourier features: the rotating orbit's basin is
# striped in omega (stripes about 0.25 rad/s wide), which a plain network smooths over
surrogate = {"fourier": 5, "hidden": (48, 48, 48)}
# DOP853 at pybasin's tolerances: 2.3-3.1 times fewer steps than DOPRI5, the same labels on pybasin's points
# (docs/attractors.md, "The integrator")
options = {"method": "dop853"}
