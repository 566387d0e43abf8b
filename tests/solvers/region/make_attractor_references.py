"""Writes ``data/attractor_references.json``: reference labels of pybasin's Duffing and Lorenz cases, by an
implementation that shares nothing with ``solvers.attractor_labels`` but the equations.

    python tests/solvers/region/make_attractor_references.py

Each point runs under scipy's DOP853 at rtol = atol = 1e-10 from t = 0 to 1000 s, and is
classified as pybasin 0.2.0's case studies classify it (its setups' features and 1-NN on its
templates' features, its escape rule):

* Duffing (delta 0.08, k3 1, A 0.2): features max and standard deviation of x over t in [900, 1000]
  at 0.2 s, 1-NN against pybasin's five templates' features;
* Lorenz (sigma 0.12, r 0, b -0.6): "unbounded" where a coordinate exceeds 200 in magnitude,
  else the 1-NN of the mean of x over [900, 1000] against the two chaotic templates'.

The points are uniform draws (seed 20261224) from pybasin's boxes: [-1, 1] x [-0.5, 1] for
Duffing, [-10, 10] x [-20, 20] x {0} for Lorenz.
"""

import json
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

OUT = Path(__file__).parent / "data" / "attractor_references.json"
N = 60
DUFFING_TEMPLATES = {"y1": [-0.21, 0.02], "y2": [1.05, 0.77], "y3": [-0.67, 0.02], "y4": [-0.46, 0.30],
                     "y5": [-0.43, 0.12]}
LORENZ_TEMPLATES = {"chaotic attractor 1": [0.8, -3.0, 0.0], "chaotic attractor 2": [-0.8, 3.0, 0.0]}
TAIL = np.linspace(900.0, 1000.0, 501)


def duffing(t, y):
    return [y[1], -0.08 * y[1] - y[0] ** 3 + 0.2 * np.cos(t)]


def lorenz(t, y):
    x, yy, z = y
    return [0.12 * (yy - x), -x * z - yy, x * yy + 0.6 * z]


def escape(t, y):
    return 200.0 - np.max(np.abs(y))


escape.terminal = True


def tail(f, y0, events=None):
    sol = solve_ivp(f, (0.0, 1000.0), y0, method="DOP853", rtol=1e-10, atol=1e-10, t_eval=TAIL, events=events)
    return sol.status == 1, sol.y


def duffing_features(y0):
    x = tail(duffing, y0)[1][0]
    return np.array([x.max(), x.std()])


def main() -> None:
    rng = np.random.default_rng(20261224)
    zd = rng.uniform([-1.0, -0.5], [1.0, 1.0], (N, 2))
    zl = np.column_stack([rng.uniform([-10.0, -20.0], [10.0, 20.0], (N, 2)), np.zeros(N)])
    names = list(DUFFING_TEMPLATES)
    feats = np.array([duffing_features(p) for p in DUFFING_TEMPLATES.values()])
    dl = [names[int(np.argmin(np.linalg.norm(feats - duffing_features(p), axis=1)))] for p in zd]
    means = {k: tail(lorenz, p, escape)[1][0].mean() for k, p in LORENZ_TEMPLATES.items()}
    ll = []
    for p in zl:
        escaped, y = tail(lorenz, p, escape)
        ll.append("unbounded" if escaped else min(means, key=lambda k: abs(means[k] - y[0].mean())))
    OUT.write_text(json.dumps({"note": __doc__.split("\n\n")[0], "duffing": {"z": zd.tolist(), "labels": dl},
                               "lorenz": {"z": zl.tolist(), "labels": ll}}, indent=1))


if __name__ == "__main__":
    main()
