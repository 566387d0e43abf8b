"""The peer's side of ``bench_generic.py --peer-python``: pybasin 0.2.0 on its own case studies, one core.

    PYTHONPATH=PYBASIN_CHECKOUT PEER_PYTHON benchmarks/peer_pybasin.py CASE N OUT.json

Run by the peer's interpreter (pybasin needs Python >= 3.12 and JAX), with its repository's
``case_studies/`` importable.  The case's own setup (``setup_<case>_system``: tolerances 1e-8 /
1e-6, horizon, tail, feature extractor, 1-NN classifier on template runs), its sampler seeded as
its integration tests seed it (``set_seed(42)``, CPU), caching off so that every run integrates.
Writes the seconds of ``BasinStabilityEstimator.run`` twice in one process (the first with JAX's
compilation, the second without), the points, labels and basin stabilities.
This file imports nothing of the project and is not imported by it.
"""

import importlib
import json
import sys
import time

SETUPS = {
    "duffing": ("case_studies.duffing_oscillator.setup_duffing_oscillator_system", "setup_duffing_oscillator_system"),
    "lorenz": ("case_studies.lorenz.setup_lorenz_system", "setup_lorenz_system"),
    "friction": ("case_studies.friction.setup_friction_system", "setup_friction_system"),
    "pendulum": ("case_studies.pendulum.setup_pendulum_system", "setup_pendulum_system"),
}


def main(case: str, n: int, out: str) -> None:
    import torch

    torch.set_num_threads(1)
    from pybasin.basin_stability_estimator import BasinStabilityEstimator
    from pybasin.utils import set_seed

    module, fn = SETUPS[case]
    seconds = []
    for _ in range(2):
        set_seed(42)
        props = getattr(importlib.import_module(module), fn)()
        solver = props["solver"].clone(device="cpu", cache_dir=None)
        sampler = props["sampler"]
        sampler.min_limits, sampler.max_limits = sampler.min_limits.cpu(), sampler.max_limits.cpu()
        sampler.device = torch.device("cpu")
        bse = BasinStabilityEstimator(n=n, ode_system=props["ode_system"], sampler=sampler, solver=solver,
                                      feature_extractor=props.get("feature_extractor"),
                                      predictor=props.get("estimator"),
                                      template_integrator=props.get("template_integrator"), feature_selector=None)
        t = time.perf_counter()
        result = bse.run()
        seconds.append(time.perf_counter() - t)
    labels = [str(x) for x in bse.solution.labels]
    with open(out, "w") as fh:
        json.dump({"case": case, "n": n, "seconds": seconds[0], "seconds_warm": seconds[1],
                   "points": bse.y0.cpu().tolist(), "labels": labels,
                   "basin_stability": {str(k): float(v) for k, v in result["basin_stability"].items()}}, fh)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3])
