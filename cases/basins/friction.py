"""The stick-slip friction oscillator on a moving belt: steady sliding or a stick-slip cycle (Stender 2021).

disp' = vel, vel' = -disp - 2 xi vel - friction (slip), with a stick phase at the belt's speed;
v_d = 1.5, xi = 0.05, static / dynamic friction 2, dynamic 0.5, v0 = 0.5, the smoothing of pybasin's
case (tanh(200 .)).  Initial states in [-2, 2] x [0, 2], runs to 500 s, the tail from 400 s.
"""

import torch

VD, XI, MUSD, MUD, V0, SMOOTH = 1.5, 0.05, 2.0, 0.5, 0.5, 200.0


def f(t, z):
    disp, vel = z[:, 0], z[:, 1]
    vrel = vel - VD
    friction = MUD + MUD * (MUSD - 1.0) * torch.exp(-vrel.abs() / V0)
    slip, trans = vrel.abs() > 1e-4, (disp + 2 * XI * vel).abs() > MUD * MUSD
    acc = torch.where(slip, -disp - 2 * XI * vel - torch.tanh(SMOOTH * vrel) * friction,
                      torch.where(trans, -disp - 2 * XI * vel + MUD * MUSD * torch.tanh(SMOOTH * friction), -(vel - VD)))
    return torch.stack([torch.where(slip | trans, vel, torch.full_like(vel, VD)), acc], 1)


name = "friction oscillator"
lower, upper = [-2.0, 0.0], [2.0, 2.0]
names = ["disp", "vel"]
escape = ([-20.0, -20.0], [20.0, 20.0])
horizon, transient = 500.0, 400.0
known = {"FP": [1.0, 1.0], "LC": [2.0, 2.0]}
