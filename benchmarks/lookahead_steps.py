"""What the look ahead's step count costs in accuracy: a run's model refitted with other RK4 step counts.

The look ahead reads each point as the plant's state ``lookahead`` seconds later, after
``lookahead_steps`` fixed RK4 steps (``StabilitySurrogate``'s parameters); its cost per query is
proportional to the steps.  For each step count given, this refits the model of a ``roa train`` run
on the run's own training rows (its stored labels, no simulation) with the run model's other
parameters, calibrates it on the run's validation rows, and scores it at 0.5 on the run's test rows
(uniform and band test points together) and on the test rows where the run's own model is unsure
(0.001 < P < 0.999), side by side with a refit at the run model's own step count.

Run: ``python benchmarks/lookahead_steps.py RUN_DIR [--steps 20,10,5]`` (``RUN_DIR`` holds
``model.pt`` and ``labels.zarr``, as ``roa train --out`` writes them).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout this script sits in

from sampling.refit import TRAINING_SOURCES, label_rows  # noqa: E402
from sampling.store import LabelStore, StoredLabels  # noqa: E402
from sampling.systems import system_for_case  # noqa: E402
from solvers import resolve_case  # noqa: E402
from solvers.region.labels import label_horizon  # noqa: E402
from surrogate import StabilitySurrogate  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a roa train output directory")
    ap.add_argument("--steps", default="20,10,5", help="comma-separated RK4 step counts to refit with")
    args = ap.parse_args()
    torch.set_num_threads(1)
    store = args.run / "labels.zarr"
    st = LabelStore(store, LabelStore.runs(store)[0], mode="r")
    case = resolve_case(st.attrs.get("case", "seed"))
    system, _ = system_for_case(case, st.attrs.get("system", "pre-fault"))
    data = st.read()
    kind = st.attrs.get("kind", "tlroa")
    same = label_rows(data, kind, label_horizon(kind, float(st.attrs.get("horizon", case.horizon))))
    data = StoredLabels(**{k: getattr(data, k)[same] for k in StoredLabels.__dataclass_fields__})  # the run's labels
    train, val, test = data.select(*TRAINING_SOURCES), data.select("validation"), data.select("test")
    own = StabilitySurrogate.load(args.run / "model.pt", system=system)
    if own.lookahead_ is None:
        raise SystemExit(f"the model in {args.run} has no look ahead")
    p_own = own.stable_proba(test.z, screen=False)
    unsure = (p_own > 1e-3) & (p_own < 1 - 1e-3)
    print(f"{args.run}: {len(train)} training, {len(val)} validation, {len(test)} test rows "
          f"({int(test.label.sum())} stable, {int(unsure.sum())} where the run's model is unsure); "
          f"the run's model ({own.lookahead_steps} steps): {100 * ((p_own >= 0.5) == test.label).mean():.3f} % / "
          f"{100 * ((p_own[unsure] >= 0.5) == test.label[unsure]).mean():.2f} %")
    print("| steps | fit [s] | test accuracy | where the run's model is unsure |")
    print("|---:|---:|---:|---:|")
    for steps in (int(v) for v in args.steps.split(",")):
        params = {**own.get_params(), "lookahead_steps": steps, "out_of_domain": "ignore"}
        model = StabilitySurrogate(**params)
        t = time.perf_counter()
        model.fit(train.z, train.label)
        seconds = time.perf_counter() - t
        model.calibrate(val.z, val.label)
        p = model.stable_proba(test.z, screen=False)
        right = (p >= 0.5) == test.label
        print(f"| {steps} | {seconds:.0f} | {100 * right.mean():.3f} % | {100 * right[unsure].mean():.2f} % |",
              flush=True)


if __name__ == "__main__":
    main()
