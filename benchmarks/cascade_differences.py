"""Where a model's screens answer otherwise than the model alone, on the solver-labelled test points of its run.

For each ``roa train`` output directory given: the model with its cascade of screens and the same
model without them (``screen_ = None``) answer every stored test point of the run (source
``test`` of its ``labels.zarr``: the uniform and band test sets and the bands' bisection steps,
within 2^-12 of a crossing), without and with verification; printed are the points whose answers
differ, with the model's own P(stable), the look-ahead steps of the screen that answered, the
answer and the solver's label, and the count of wrong answers of each.

Run: ``python benchmarks/cascade_differences.py runs/three_strings [runs/five_strings ...]``.
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout this script sits in

from sampling.store import LabelStore  # noqa: E402
from sampling.systems import load_with_labeller  # noqa: E402


def differences(run: Path) -> None:
    model = load_with_labeller(run / "model.pt")
    store = run / "labels.zarr"
    test = LabelStore(store, LabelStore.runs(store)[0], mode="r").read().select("test")
    alone = copy.deepcopy(model)
    alone.screen_ = None
    p_model = alone.stable_proba(test.z, out_of_domain="ignore")
    print(f"{run}: {len(test):,} test points; screens at steps {model.screen_.steps if model.screen_ else ()}")
    for verify in (False, True):
        got = model.answer(test.z, verify=verify, out_of_domain="ignore")
        ref = alone.answer(test.z, verify=verify, out_of_domain="ignore")
        differ = np.nonzero(got.stable != ref.stable)[0]
        print(f"  {'verified' if verify else 'plain'}: {len(differ)} answers differ; wrong: cascade "
              f"{int((got.stable != test.label).sum())}, model alone {int((ref.stable != test.label).sum())}; "
              f"answered by a screen {got.counts()['screen']:,}, sent to the solver {got.counts()['solver']:,}")
        for i in differ:
            print(f"    point {i}: model P {p_model[i]:.4f}, screen after {got.steps[i]} steps says "
                  f"{'stable' if got.stable[i] else 'unstable'}, solver {'stable' if test.label[i] else 'unstable'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="roa train output directories")
    args = ap.parse_args()
    torch.set_num_threads(1)
    for run in args.runs:
        differences(Path(run))


if __name__ == "__main__":
    main()
