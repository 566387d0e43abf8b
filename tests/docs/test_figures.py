"""The README's gallery: every figure is committed, small, and shown beside the command that made it."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text()


def _make():
    spec = importlib.util.spec_from_file_location("figures_make", ROOT / "docs" / "figures" / "make.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


MAKE = _make()
FIGURES = [(step, name) for step in MAKE.STEPS for _, name in step.figures]


def test_every_step_is_a_roa_command():
    from sampling.cli import build_parser

    parser = build_parser()
    for step in MAKE.STEPS:
        parser.parse_args(list(step.argv))  # a renamed flag fails here, not in the gallery run


@pytest.mark.parametrize("step,name", FIGURES, ids=[n for _, n in FIGURES])
def test_figure_is_committed_small_and_shown_with_its_command(step, name):
    path = ROOT / "docs" / "figures" / name
    assert path.is_file(), f"docs/figures/{name} is missing: run python docs/figures/make.py"
    assert path.stat().st_size <= MAKE.MAX_BYTES
    link = f"(docs/figures/{name})"
    assert link in README, f"README does not show docs/figures/{name}"
    # the command that wrote it stands in the README before the picture
    before = README[: README.index(link)]
    assert step.command in before, f"README does not show `{step.command}` before docs/figures/{name}"
