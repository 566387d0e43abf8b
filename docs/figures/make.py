"""Regenerate the README's gallery: run the shipped ``roa`` commands, copy the figures they write.

    python docs/figures/make.py               # all steps, outputs under runs/gallery/
    python docs/figures/make.py --skip-run    # only copy/compress what runs/gallery/ already holds
    python docs/figures/make.py --only post-fault --only cct   # only the steps whose command says so

Each figure in the README is one file written by one ``roa`` command in :data:`STEPS`; the README
shows that command beside the picture (``tests/docs/test_figures.py`` checks that they agree).
The copies in ``docs/figures/`` are compressed (palette PNG, downscaled if needed) to stay under
:data:`MAX_BYTES` each.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
#: Where the commands write; relative to the repository root, as the README shows it.
RUNS = "runs/gallery"
#: Largest size of one committed figure [bytes].
MAX_BYTES = 200_000


@dataclass(frozen=True)
class Step:
    """One ``roa`` command and the figures it writes.

    Attributes
    ----------
    argv : tuple of str
        Arguments after ``roa``.
    figures : tuple of (str, str)
        ``(file the command writes, name of the copy in docs/figures/)``.
    """

    argv: tuple[str, ...]
    figures: tuple[tuple[str, str], ...] = ()

    @property
    def command(self) -> str:
        """The command line as the README shows it."""
        return "roa " + " ".join(self.argv)


STEPS = (
    Step(("tlroa", "--case", "seed", "--out", f"{RUNS}/tlroa"),
         ((f"{RUNS}/tlroa/tlroa.png", "tlroa.png"),)),
    Step(("train", "--case", "seed", "--baseline", "--out", f"{RUNS}/seed"),
         ((f"{RUNS}/seed/learning_curve.png", "learning_curve.png"),)),
    Step(("slice", f"{RUNS}/seed/model.pt", "--normal", "1,1,1,1", "--intercept", "30", "--out",
          f"{RUNS}/slice.png"),
         ((f"{RUNS}/slice.png", "slice.png"),)),
    Step(("train", "--case", "seed", "--system", "post-fault", "--budget", "4000", "--out", f"{RUNS}/post")),
    Step(("cct", "--case", "seed", "--model", f"{RUNS}/post/model.pt", "--verify", "--out", f"{RUNS}/cct"),
         ((f"{RUNS}/cct/fault_trajectory.png", "fault_trajectory.png"),
          (f"{RUNS}/cct/clearing_traces.png", "clearing_traces.png"))),
    Step(("study", "cases/study_pll_gains.toml", "--out", f"{RUNS}/study"),
         ((f"{RUNS}/study/cct.png", "study_cct.png"),)),
    Step(("basins", "cases/basins/duffing.py", "--points", "4000", "--out", f"{RUNS}/duffing"),
         ((f"{RUNS}/duffing/basins.png", "duffing_basins.png"),)),
)


def compress(src: Path, dst: Path, max_bytes: int = MAX_BYTES) -> int:
    """Copy a PNG as a palette image, downscaled until it is at most ``max_bytes``; its size [bytes]."""
    from PIL import Image

    img = Image.open(src).convert("RGB")
    scale = 1.0
    while True:
        w, h = max(1, round(img.width * scale)), max(1, round(img.height * scale))
        out = img if scale == 1.0 else img.resize((w, h), Image.LANCZOS)
        out.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(dst, optimize=True)
        size = dst.stat().st_size
        if size <= max_bytes or scale < 0.3:
            break
        scale *= 0.85
    if size > max_bytes:
        raise RuntimeError(f"{dst.name} is {size} bytes even at {scale:.2f} of its size")
    return size


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-run", action="store_true", help="do not run the commands, only copy their figures")
    ap.add_argument("--only", action="append", default=None, metavar="TEXT",
                    help="only the steps whose command contains TEXT (repeatable: any of them)")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from sampling.cli import main as roa

    os.chdir(ROOT)
    steps = [s for s in STEPS if args.only is None or any(t in s.command for t in args.only)]
    if not steps:
        print(f"no step's command contains any of {args.only}", file=sys.stderr)
        return 2
    for step in steps:
        if not args.skip_run:
            print(f"$ {step.command}", flush=True)
            t0 = time.perf_counter()
            rc = roa(list(step.argv))
            if rc != 0:
                print(f"failed with exit status {rc}: {step.command}", file=sys.stderr)
                return rc
            print(f"  {time.perf_counter() - t0:.0f} s", flush=True)
        for src, name in step.figures:
            size = compress(ROOT / src, HERE / name)
            print(f"  docs/figures/{name}: {size / 1000:.0f} kB (from {src})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
