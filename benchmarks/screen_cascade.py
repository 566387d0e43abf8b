"""Where a model's screens should read its look ahead: a stored run's screens refitted at several places, side by side.

For a directory ``roa train`` wrote (its ``model.pt`` and ``labels.zarr``), the model's cascade of
screens is distilled again (:func:`sampling.screening.add_screen`, the run's own training points,
initial region and horizon, the sizes ``roa train`` gives the run) once for each ``--at`` (shares of
the look ahead's RK4 steps at which screens read the state, ``0`` the plain point) and each
``--epochs`` (default: those ``roa train`` gives the run), one torch thread.  For each it prints
the seconds the screens took (the share of ``roa train`` they add), each screen's training points
and seconds, and the share of each kind of held-out point the cascade answers; each model is
saved under ``--out`` for ``benchmarks/bench_query.py --models OUT/*.pt``, which gives the query
rates and differences.

Run: ``python benchmarks/screen_cascade.py RUN_DIR --at 0 0,0.5 0,0.25,0.5,0.75 [--epochs 30 60] [--case CASE] --out DIR``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout this script sits in

from sampling.defaults import budget_settings, defaults_for  # noqa: E402
from sampling.refit import TRAINING_SOURCES, open_store_run  # noqa: E402
from sampling.screening import add_screen  # noqa: E402
from sampling.systems import load_with_labeller  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a directory roa train wrote (model.pt, labels.zarr)")
    ap.add_argument("--at", nargs="+", default=["0", "0,0.25,0.5,0.75"], help="screens' shares of the look ahead, comma-separated")
    ap.add_argument("--epochs", nargs="+", type=int, default=None, help="the screens' epochs (default: the run's)")
    ap.add_argument("--case", default=None, help="'seed' or a case TOML (default: the run's)")
    ap.add_argument("--out", required=True, help="directory for the refitted models")
    args = ap.parse_args()
    torch.set_num_threads(1)
    run, out = Path(args.run), Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stored = open_store_run(run / "labels.zarr", case=args.case)
    z_train = stored.store.read().select(*TRAINING_SOURCES).z
    sizes = budget_settings(defaults_for(stored.system), len(z_train))
    print(f"| {run} | screens' seconds | training points per screen | seconds per screen | answered: "
          "uniform / band / band_train / band_reverse / edge |")
    print("|---|---:|---|---|---|")
    for epochs in args.epochs or [sizes["screen_epochs"]]:
        for at in args.at:
            shares = tuple(float(a) for a in at.split(","))
            model = load_with_labeller(run / "model.pt", args.case)
            t = time.perf_counter()
            cascade = add_screen(model, z_train, 0, n_fit=sizes["screen_fit"], n_cal=sizes["screen_cal"], at=shares,
                                 ellipsoid=stored.ellipsoid, horizon=stored.horizon, epochs=epochs)
            seconds = time.perf_counter() - t
            name = f"at-{at.replace(',', '_')}-epochs-{epochs}.pt"
            model.save(out / name)
            rec = cascade.record
            answered = " / ".join(f"{100 * rec[k]:.1f} %" if k in rec else "-" for k in
                                  ("answered_uniform", "answered_band", "answered_band_train", "answered_band_reverse",
                                   "answered_edge"))
            fits = ", ".join(f"{s.record['n_fit']:,}" for s in cascade.screens)
            secs = ", ".join(f"{s.record['seconds']:.1f}" for s in cascade.screens)
            steps = ", ".join(map(str, cascade.steps))
            print(f"| steps {steps}, {epochs} epochs (`{name}`) | {seconds:.1f} | {fits} | {secs} | {answered} |", flush=True)
    print(f"\ntorch {torch.__version__}, 1 thread; screens of {sizes['screen_fit']:,} training and "
          f"{sizes['screen_cal']:,} held-out points per kind")


if __name__ == "__main__":
    main()
