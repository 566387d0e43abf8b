"""``roa slice``: a saved model in, a component table and a figure out; bad input in one line."""

import argparse
import json
import re

import numpy as np
import pytest
import torch

from sampling import cli
from sampling.cli.slice import run as cmd_slice
from sampling.systems import system_for_model
from solvers import ODESystem
from surrogate import StabilitySurrogate

TINY = dict(hidden=(16, 16), n_members=2, epochs=30, seed=0)


def _cup_rhs(t, x):
    u = torch.stack([x[:, 0], x[:, 1], x[:, 2] - 2.0 * (x[:, 0] ** 2 + x[:, 1] ** 2)], 1)
    du = -u * (1 - (u**2).sum(1, keepdim=True))
    return torch.stack([du[:, 0], du[:, 1], du[:, 2] + 4.0 * (x[:, 0] * du[:, 0] + x[:, 1] * du[:, 1])], 1)


@pytest.fixture(scope="module")
def cup_model(tmp_path_factory):
    """A tiny surrogate of the closed-form cup (unit ball bent by x3 -> x3 + 2 (x1^2 + x2^2))."""
    system = ODESystem(_cup_rhs, 3, [0, 0, 0], [-1.5, -1.5, -3.5], [1.5, 1.5, 3.5],
                       names=["x1", "x2", "x3"], units=["rad", "rad", "rad/s"], name="cup")
    z = np.random.default_rng(0).uniform(system.lower, system.upper, (2000, 3))
    u3 = z[:, 2] - 2.0 * (z[:, 0] ** 2 + z[:, 1] ** 2)
    y = z[:, 0] ** 2 + z[:, 1] ** 2 + u3**2 < 1
    path = tmp_path_factory.mktemp("cup") / "cup.pt"
    StabilitySurrogate(system, kind="roa", horizon=10.0, **TINY).fit(z, y).save(path)
    return path


@pytest.fixture(scope="module")
def plant_model(seed_system, tmp_path_factory):
    """A tiny surrogate of the seed plant, trained on an ellipse around the equilibrium."""
    s = seed_system
    z = np.random.default_rng(1).uniform(s.lower, s.upper, (1500, 4))
    d = (z - s.z0) / [3.0, 20.0, 3.0, 20.0]
    path = tmp_path_factory.mktemp("plant") / "plant.pt"
    StabilitySurrogate(s, kind="tlroa", horizon=2.25, **TINY).fit(z, (d**2).sum(1) < 1).save(path)
    return path


def _args(model, out, **kw):
    base = dict(model=str(model), normal="0,0,1", intercept=1.5, resolution=41, no_verify=True, case=None,
                n_verify=3, connectivity="face", json=None, out=str(out))
    base.update(kw)
    return argparse.Namespace(**base)


@pytest.fixture
def roa():
    """``sampling.cli.main``, the ``roa`` entry point."""
    return cli.main


def test_slice_without_verification_prints_a_table_and_writes_the_figure(cup_model, tmp_path, capsys):
    out, js = tmp_path / "figs" / "slice.png", tmp_path / "slice.json"
    assert cmd_slice(_args(cup_model, out, json=str(js))) == 0
    text = capsys.readouterr().out
    assert "hyperplane [0, 0, 1] . z = 1.5" in text and "summary:" in text and "not checked" in text
    assert out.stat().st_size > 5000 and out.read_bytes()[:4] == b"\x89PNG"
    report = json.loads(js.read_text())
    assert report["slice"]["shape"] == [41, 41] and report["verified"] is False


def test_the_command_line_verifies_a_plant_model_with_its_recorded_case(plant_model, seed_system, tmp_path, capsys, roa):
    z0 = seed_system.z0
    out = tmp_path / "plant.png"
    argv = ["slice", str(plant_model), "--normal", "1,1,1,1", "--intercept", f"{z0.sum() + 0.3}",
            "--resolution", "17", "--n-verify", "2", "--out", str(out)]
    assert roa(argv) == 0
    text = capsys.readouterr().out
    assert re.search(r"\n +1 +main +stable +\d+ .* +2/2 +confirmed", text), text
    assert "solver (tlroa, horizon 2.25 s)" in text
    assert out.stat().st_size > 5000
    assert roa(argv[:-2] + ["--case", "seed", "--no-verify", "--out", str(out)]) == 0
    assert system_for_model(StabilitySurrogate.load(plant_model).metadata_).fingerprint == seed_system.fingerprint


@pytest.mark.parametrize(
    "extra,match",
    [
        (["MISSING.pt", "--normal", "0,0,1", "--intercept", "0"], "no such file"),
        (["MODEL", "--normal", "0,a,1", "--intercept", "0", "--no-verify"], "--normal must be"),
        (["MODEL", "--normal", "1,1,1,1", "--intercept", "0", "--no-verify"], "4 entries but the model has 3"),
        (["MODEL", "--normal", "0,0,1", "--intercept", "99", "--no-verify"], "misses the domain box"),
        (["MODEL", "--normal", "0,0,1", "--intercept", "0", "--resolution", "1", "--no-verify"], "at least 2"),
        (["MODEL", "--normal", "0,0,1", "--intercept", "0"], "cannot verify"),
        (["MODEL", "--normal", "0,0,1", "--intercept", "0", "--case", "nope.toml"], "neither 'seed'"),
        (["MODEL", "--normal", "0,0,1", "--intercept", "0", "--case", "seed"], "fingerprint"),
        (["MODEL", "--normal", "0,0,1"], "required"),
    ],
)
def test_bad_input_exits_2_with_one_line(cup_model, tmp_path, capsys, roa, extra, match):
    argv = ["slice", *[str(cup_model) if a == "MODEL" else str(tmp_path / a) if a.endswith(".pt") else a for a in extra]]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "x.png")]
    assert roa(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("roa: error:") and "\n" not in err and match in err
    assert not (tmp_path / "x.png").exists()


def test_bad_output_paths(cup_model, tmp_path, capsys, roa):
    for out in (str(tmp_path), str(tmp_path / "fig.nope")):
        assert roa(["slice", str(cup_model), "--normal", "0,0,1", "--intercept", "0", "--no-verify", "--out", out]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--out" in err
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a model")
    assert roa(["slice", str(corrupt), "--normal", "0,0,1", "--intercept", "0", "--no-verify", "--out",
                str(tmp_path / "c.png")]) == 2
    assert "not a surrogate file" in capsys.readouterr().err
