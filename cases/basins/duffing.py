"""The forced Duffing oscillator with five coexisting periodic attractors (Thomson and Stewart, Fig. 1.9).

x'' + delta x' + k3 x^3 = A cos(t), delta = 0.08, k3 = 1, A = 0.2; pybasin's and bSTAB's case:
initial states in [-1, 1] x [-0.5, 1], runs to 1000 s, the tail from 900 s; five templates.
"""

import math

import torch

DELTA, K3, A = 0.08, 1.0, 0.2


def f(t, z):
    x, v = z[:, 0], z[:, 1]
    return torch.stack([v, -DELTA * v - K3 * x ** 3 + A * torch.cos(t)], 1)


name = "Duffing oscillator"
lower, upper = [-1.0, -0.5], [1.0, 1.0]
names, units = ["x", "v"], ["-", "1/s"]
forcing_period = 2 * math.pi
horizon, transient = 1000.0, 900.0
known = {"y1": [-0.21, 0.02], "y2": [1.05, 0.77], "y3": [-0.67, 0.02], "y4": [-0.46, 0.30], "y5": [-0.43, 0.12]}
