"""``roa network``: the scan, fit and reduced case of a network file, and its one-line errors."""

import json
from pathlib import Path

import numpy as np

from sampling.cli import main
from solvers import load_case, seed_case

CASES = Path(__file__).resolve().parents[2] / "cases"


def test_seed_network_reduces_to_the_seed_port_matrices(tmp_path, capsys):
    assert main(["network", str(CASES / "seed_network.toml"), "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "state dimension 4" in text and "Z12" in text
    fit = json.loads((tmp_path / "fit.json").read_text())
    assert fit  # the fit is written for other tools
    for name in ("scan.csv", "scan.png", "case.toml"):
        assert (tmp_path / name).stat().st_size > 0
    reduced, seed = load_case(tmp_path / "case.toml"), seed_case()
    np.testing.assert_allclose(reduced.network.R, seed.network.R, rtol=1e-9)
    np.testing.assert_allclose(reduced.network.L, seed.network.L, rtol=1e-9)


def test_equivalents_set_the_state_dimension(tmp_path, capsys):
    assert main(["network", str(CASES / "three_strings.toml"), "--equivalents", "each", "--out", str(tmp_path / "a")]) == 0
    assert "state dimension 8" in capsys.readouterr().out
    assert main(["network", str(CASES / "three_strings.toml"), "--equivalents", "one", "--out", str(tmp_path / "b")]) == 0
    assert "state dimension 4" in capsys.readouterr().out


def test_bad_input_is_one_line(tmp_path, capsys):
    for argv, fragment in (
        (["network", str(CASES / "three_strings.toml"), "--equivalents", "0", "--out", str(tmp_path)], "--equivalents"),
        (["network", str(tmp_path / "missing.toml"), "--out", str(tmp_path)], "missing.toml"),
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("roa: error:") and fragment in err and "\n" not in err
