"""The ``roa`` command: tlroa, train, query, and one-line errors with exit status 2.

``roa train`` on the seed plant is run once per module.  To fit the shared 2-core machine its
sizes are cut below what the command line reaches (validation and pool sizes of the learner,
seed points and bisection steps of the band test sets) by wrapping the library functions the
command calls; the command's own code path is unchanged.
"""

import io
import json

import numpy as np
import pytest
from roa_cli import assert_one_line_error, run_main, small_training_run

from sampling.cli import main
from surrogate import StabilitySurrogate


TRAIN_BUDGET, TRAIN_BATCH, HORIZON = 150, 60, 1.5


# ---------------------------------------------------------------------- tlroa
def test_tlroa_writes_files_and_summary(tmp_path, capsys):
    out = tmp_path / "tl"
    rc = main(["tlroa", "--case", "seed", "--n-initial", "20", "--samples", "3", "--out", str(out)])
    stdout, stderr = capsys.readouterr()
    assert rc == 0, stderr
    for name in ("tlroa.png", "tlroa.npz", "tlroa.json", "initial_region.png"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "tlroa.json").read_text())
    assert summary["case"] == "seed" and summary["runs"] == 20 and summary["horizon_s"] == 2.25
    assert summary["boundary_points"] + summary["status"].get("FINISHED", 0) >= 20
    assert 0 < summary["interior_points_in_domain"] <= summary["interior_points"] <= 20 * 3
    with np.load(out / "tlroa.npz") as f:
        assert f["initial"].shape == (20, 4) and f["interior"].shape == (summary["interior_points"], 4)
        assert f["boundary"].shape == (summary["boundary_points"], 4) and float(f["horizon"]) == 2.25
    for key in ("case", "fingerprint", "equilibrium", "jacobian_eigenvalues", "runs", "boundary_points"):
        assert any(line.startswith(key) for line in stdout.splitlines()), key
    assert "wrote" in stdout and "tlroa.png" in stdout


# ---------------------------------------------------------------------- train
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("train")
    rc, stdout, stderr = small_training_run([
        "train", "--case", "seed", "--budget", TRAIN_BUDGET, "--batch-size", TRAIN_BATCH,
        "--horizon", HORIZON, "--test-points", 200, "--no-baseline", "--quiet", "--out", out,
    ], n_val=200, n_val_band=60, pool_size=1024, n_seed=300, steps=5)
    assert rc == 0, stderr
    return out, stdout, stderr


@pytest.mark.slow
def test_train_writes_model_metrics_and_figures(trained, seed_system):
    out, stdout, _ = trained
    for name in ("model.pt", "metrics.json", "learning_curve.png", "labelled_points.png"):
        assert (out / name).stat().st_size > 0, name
    m = json.loads((out / "metrics.json").read_text())
    assert m["case"] == "seed" and m["kind"] == "tlroa" and m["horizon_s"] == HORIZON
    assert m["label_budget"] == TRAIN_BUDGET and m["batch_size"] == TRAIN_BATCH
    assert m["labels_used"] == TRAIN_BUDGET == m["history"]["rounds"][-1]["labels_used"]
    assert m["rounds"] == len(m["history"]["rounds"]) - 1 >= 1
    assert m["fingerprint"] == seed_system.fingerprint
    for name in ("uniform", "band"):
        at = m["test"][name]["at_0.5"]
        assert set(at) >= {"accuracy", "false_stable_rate", "false_unstable_rate", "n"}
        assert 0 <= at["accuracy"] <= 1 and at["n"] > 0
        assert 0 <= m["test"][name]["at_threshold"]["accuracy"] <= 1
    assert m["test"]["uniform"]["at_0.5"]["n"] == 200
    # a plant whose TLRoA is ~16 % of the box: calling every point unstable scores 0.84 and misses all stable ones
    u = m["test"]["uniform"]["at_0.5"]
    assert u["accuracy"] > 0.9 and u["false_unstable_rate"] < 0.5
    model = StabilitySurrogate.load(out / "model.pt", system=seed_system)
    assert model.threshold_ == m["threshold"]["threshold"]
    assert model.horizon == HORIZON and model.kind == "tlroa"
    assert "test_metrics" in model.metadata_ and model.metadata_["active_learning"]["labels_used"] == TRAIN_BUDGET
    assert (out / "checkpoints" / "state.json").exists()
    assert stdout.startswith("case seed:") and "test accuracy" in stdout and "wrote" in stdout
    for name in ("uniform", "band"):  # the Clopper-Pearson bound of the false-stable rate
        at = m["test"][name]["at_threshold"]
        assert at["false_stable_rate"] <= at["false_stable_upper_95"] <= 1
        assert at["n_false_stable"] <= at["n_unstable"]
        assert 0 <= m["test"][name]["verified"]["fraction_verified"] <= 1
    assert "95 % upper bound (Clopper-Pearson)" in stdout and "verified queries" in stdout
    assert list(model.verify_margin_) == m["verify_margin"] and min(m["verify_margin"]) >= 0
    assert set(m["phase_seconds"]) >= {"active_learning", "training_in_rounds", "calibration_and_test_sets"}
    assert m["history"]["baseline"] == []  # the baseline is trained only with --baseline
    # the look-ahead model comes with its screen, saved, with its intervals and the test points it answered
    assert model.screen_ is not None and m["screen"]["stages"] == model.screen_.to_dict()["stages"]
    assert model.screen_.steps == (0,)  # at d = 4 the plain screen alone
    assert {tuple(iv["margin"]) for iv in m["screen"]["stages"][0]["intervals"]} >= {(0.0, 0.0)}
    assert all(0 <= m["test"][name]["screened"] <= 1 for name in ("uniform", "band"))
    assert "screens (networks on the point itself," in stdout and m["phase_seconds"]["screen"] >= 0


@pytest.mark.parametrize("flag, want", [([], True), (["--no-screen"], False)])
def test_train_screen_option_reaches_the_pipeline(flag, want, tmp_path, monkeypatch):
    from sampling import training

    seen = {}

    def spy(system, ellipsoid, **kw):
        seen.update(kw)
        raise RuntimeError("stop")

    monkeypatch.setattr(training, "train_system", spy)
    with pytest.raises(RuntimeError, match="stop"):
        main(["train", "--case", "seed", "--budget", "100", "--quiet", "--out", str(tmp_path / "o"), *flag])
    assert seen["screen"] is want


def test_query_verify_labels_the_unsure_points_with_the_solver(trained, points, tmp_path, seed_system):
    from solvers import label, lyapunov_ellipsoid

    out = trained[0]
    npy = tmp_path / "pts.npy"
    np.save(npy, points)
    rc, stdout, stderr = run_main(["query", out / "model.pt", npy, "--verify", "--margin", "1"])
    assert rc == 0, stderr
    assert f"verified {len(points)} of {len(points)} points" in stderr
    header, table = parse_table(stdout)
    assert header[-3:] == ["stable", "stage", "verified"] and np.all(table[:, -1] == 1.0)
    assert np.all(table[:, -2] == 2.0)  # the stage: the solver's answer everywhere
    want = label(seed_system, points, horizon=HORIZON, kind="tlroa", ellipsoid=lyapunov_ellipsoid(seed_system))
    np.testing.assert_array_equal(table[:, -3], want.astype(float))
    rc, stdout, _ = run_main(["query", out / "model.pt", npy, "--verify", "--margin", "0"])
    assert rc == 0 and np.all(parse_table(stdout)[1][:, -1] == 0.0)
    rc, _, err = run_main(["query", out / "model.pt", npy, "--margin", "0.1"])
    assert_one_line_error(rc, err, "--margin needs --verify")


@pytest.fixture(scope="module")
def points(trained, seed_system):
    rng = np.random.default_rng(5)
    z = np.vstack([seed_system.z0, rng.uniform(seed_system.lower, seed_system.upper, (4, seed_system.dim))])
    return z


def parse_table(text):
    lines = text.strip().splitlines()
    return lines[0].split(","), np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])


def test_query_csv_prints_header_and_rows(trained, points, tmp_path, seed_system):
    out = trained[0]
    model = StabilitySurrogate.load(out / "model.pt", system=seed_system)  # a look-ahead model queries with it
    csv = tmp_path / "pts.csv"
    np.savetxt(csv, points, delimiter=",", header=",".join(model.names_), comments="")
    rc, stdout, stderr = run_main(["query", out / "model.pt", csv])
    assert rc == 0 and stderr == ""
    header, table = parse_table(stdout)
    assert header == [*model.names_, "p_stable", "uncertainty", "stable", "stage"]
    assert table.shape == (len(points), len(header))
    p = table[:, -4]
    assert np.all((p >= 0) & (p <= 1))
    np.testing.assert_allclose(p, model.stable_proba(points), atol=1e-5)
    np.testing.assert_array_equal(table[:, -2], (model.stable_proba(points) >= model.threshold_).astype(float))
    np.testing.assert_array_equal(table[:, -1], np.where(model.screened(points), 0.0, 1.0))
    assert table[0, -2] == 1.0  # the equilibrium is stable
    # without a header line too
    np.savetxt(csv, points, delimiter=",")
    rc, stdout2, _ = run_main(["query", out / "model.pt", csv])
    assert rc == 0 and stdout2 == stdout


def test_query_npy_input_and_out_files(trained, points, tmp_path):
    model_path = trained[0] / "model.pt"
    npy = tmp_path / "pts.npy"
    np.save(npy, points)
    rc, printed, _ = run_main(["query", model_path, npy])
    assert rc == 0
    header, table = parse_table(printed)

    rc, stdout, _ = run_main(["query", model_path, npy, "--out", tmp_path / "res.csv"])
    assert rc == 0 and f"wrote {len(points)} rows" in stdout
    lines = (tmp_path / "res.csv").read_text().strip().splitlines()
    assert lines[0].split(",") == header and len(lines) == len(points) + 1
    np.testing.assert_allclose(np.loadtxt(tmp_path / "res.csv", delimiter=",", skiprows=1), table, rtol=1e-5, atol=1e-6)

    rc, _, _ = run_main(["query", model_path, npy, "--out", tmp_path / "res.npy"])
    assert rc == 0
    res = np.load(tmp_path / "res.npy")
    assert res.shape == table.shape
    np.testing.assert_allclose(res, table, rtol=1e-5, atol=1e-6)

    one = tmp_path / "one.npy"  # a single point as a vector
    np.save(one, points[0])
    rc, stdout, _ = run_main(["query", model_path, one])
    assert rc == 0 and len(stdout.strip().splitlines()) == 2


def test_query_warns_for_points_outside_the_domain(trained, seed_system, tmp_path):
    z = np.atleast_2d(seed_system.upper + 1.0)
    np.save(tmp_path / "far.npy", z)
    rc, stdout, stderr = run_main(["query", trained[0] / "model.pt", tmp_path / "far.npy"])
    assert rc == 0 and stderr.startswith("roa: warning:") and "outside the domain box" in stderr
    assert len(stdout.strip().splitlines()) == 2
    rc, _, stderr = run_main(["query", trained[0] / "model.pt", tmp_path / "far.npy", "--out-of-domain", "raise"])
    assert_one_line_error(rc, stderr, "outside the domain box")


# ---------------------------------------------------------------------- errors
@pytest.fixture(scope="module")
def tiny_model(seed_system, tmp_path_factory):
    """A small model of the seed plant's box, for the error paths of `roa query`."""
    rng = np.random.default_rng(0)
    z = rng.uniform(seed_system.lower, seed_system.upper, (64, seed_system.dim))
    m = StabilitySurrogate(seed_system, hidden=(4,), n_members=2, epochs=1).fit(z, np.arange(64) % 2 == 0)
    return m.save(tmp_path_factory.mktemp("tiny") / "model.pt")


@pytest.fixture
def good_points(seed_system, tmp_path):
    p = tmp_path / "good.csv"
    np.savetxt(p, np.atleast_2d(seed_system.z0), delimiter=",")
    return p


def test_query_tiny_model_works(tiny_model, good_points):
    rc, stdout, _ = run_main(["query", tiny_model, good_points])
    assert rc == 0 and len(stdout.strip().splitlines()) == 2


def test_query_a_lookahead_model_rebuilds_its_system(seed_system, tmp_path):
    """A model that reads states a flow ahead answers `roa query` through the plant case it records."""
    rng = np.random.default_rng(0)
    z = rng.uniform(seed_system.lower, seed_system.upper, (64, seed_system.dim))
    m = StabilitySurrogate(seed_system, lookahead=0.3, hidden=(4,), n_members=2, epochs=1)
    m.fit(z, np.arange(64) % 2 == 0)
    path = m.save(tmp_path / "look.pt")
    csv = tmp_path / "pts.csv"
    np.savetxt(csv, z[:5], delimiter=",")
    rc, stdout, err = run_main(["query", path, csv])
    assert rc == 0, err
    _, table = parse_table(stdout)
    np.testing.assert_allclose(table[:, -4], m.stable_proba(z[:5]), atol=1e-5)


def test_query_missing_model(tmp_path, good_points):
    assert_one_line_error(*run_main(["query", tmp_path / "nope.pt", good_points])[::2], "nope.pt", "does not exist")


def test_query_model_file_is_not_a_model(tmp_path, good_points):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a model at all")
    assert_one_line_error(*run_main(["query", bad, good_points])[::2], "bad.pt")


def test_query_missing_points(tiny_model, tmp_path):
    assert_one_line_error(*run_main(["query", tiny_model, tmp_path / "nope.csv"])[::2], "nope.csv", "does not exist")


def test_query_wrong_suffix(tiny_model, tmp_path):
    p = tmp_path / "pts.txt"
    p.write_text("0,0,0,0\n")
    assert_one_line_error(*run_main(["query", tiny_model, p])[::2], ".csv or .npy")


@pytest.mark.parametrize("kind", ["csv", "npy"])
def test_query_wrong_number_of_columns(tiny_model, tmp_path, kind):
    z = np.zeros((3, 3))
    p = tmp_path / f"pts.{kind}"
    np.save(p, z) if kind == "npy" else np.savetxt(p, z, delimiter=",")
    assert_one_line_error(*run_main(["query", tiny_model, p])[::2], "shape")


@pytest.mark.parametrize("kind", ["csv", "npy"])
def test_query_nan_in_points(tiny_model, seed_system, tmp_path, kind):
    z = np.vstack([seed_system.z0, seed_system.z0])
    z[1, 2] = np.nan
    p = tmp_path / f"pts.{kind}"
    np.save(p, z) if kind == "npy" else np.savetxt(p, z, delimiter=",")
    assert_one_line_error(*run_main(["query", tiny_model, p])[::2], "finite")


def test_query_ragged_csv(tiny_model, tmp_path):
    p = tmp_path / "pts.csv"
    p.write_text("0,0,0,0\n0,0,0\n")
    assert_one_line_error(*run_main(["query", tiny_model, p])[::2], "pts.csv")


def test_query_bad_out_suffix(tiny_model, good_points, tmp_path):
    assert_one_line_error(*run_main(["query", tiny_model, good_points, "--out", tmp_path / "r.txt"])[::2], "--out")


@pytest.mark.parametrize("command", ["tlroa", "train"])
def test_missing_case_file(tmp_path, command):
    rc, _, err = run_main([command, "--case", tmp_path / "nope.toml", "--out", tmp_path / "o"])
    assert_one_line_error(rc, err, "nope.toml")
    assert not (tmp_path / "o").exists()


@pytest.fixture
def case_file(tmp_path):
    from solvers.plant.case import save_case, seed_case

    p = tmp_path / "case.toml"
    save_case(seed_case(), p)
    return p


@pytest.mark.parametrize("command", ["tlroa", "train"])
def test_invalid_case_negative_kp(case_file, tmp_path, command):
    text = case_file.read_text()
    assert "kp = 0.025" in text
    case_file.write_text(text.replace("kp = 0.025", "kp = -0.025", 1))
    rc, _, err = run_main([command, "--case", case_file, "--out", tmp_path / "o"])
    assert_one_line_error(rc, err, "kp", "positive")


def test_case_file_not_toml(case_file, tmp_path):
    case_file.write_text("this is = = not toml [")
    assert_one_line_error(*run_main(["train", "--case", case_file, "--out", tmp_path / "o"])[::2], "case.toml")


@pytest.mark.parametrize("args, fragment", [
    (["--budget", "0"], "--budget"),
    (["--budget", "-5"], "--budget"),
    (["--batch-size", "0"], "--batch-size"),
    (["--budget", "10"], "label_budget"),
    (["--max-false-stable", "1.5"], "--max-false-stable"),
    (["--budget", "many"], "--budget"),
    (["--engine", "gpu"], "--engine"),
    (["--lookahead", "soon"], "--lookahead must be 'auto', 'none' or a duration in seconds, got 'soon'"),
    (["--lookahead", "-0.1"], "--lookahead must be a positive, finite duration in seconds, got '-0.1'"),
    (["--lookahead", "inf"], "--lookahead must be a positive, finite duration in seconds, got 'inf'"),
])
def test_train_bad_options(tmp_path, args, fragment):
    rc, _, err = run_main(["train", "--case", "seed", *args, "--out", tmp_path / "o", "--quiet"])
    assert_one_line_error(rc, err, fragment)


def test_tlroa_bad_n_initial(tmp_path):
    assert_one_line_error(*run_main(["tlroa", "--n-initial", "0", "--out", tmp_path / "o"])[::2], "--n-initial")


def test_out_is_a_file(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    assert_one_line_error(*run_main(["tlroa", "--n-initial", "5", "--out", f])[::2], "not a directory")


@pytest.mark.parametrize("argv, fragment", [
    ([], "a command is required"),
    (["train", "--bogus", "1", "--out", "x"], "--bogus"),
    (["frobnicate"], "frobnicate"),
    (["query"], "required"),
    (["tlroa"], "--out"),
])
def test_usage_errors(argv, fragment):
    assert_one_line_error(*run_main(argv)[::2], fragment)


def test_train_with_corrupt_checkpoint_is_a_one_line_error(tmp_path):
    ck = tmp_path / "o" / "checkpoints"
    ck.mkdir(parents=True)
    (ck / "state.json").write_text(json.dumps({"round": 0, "data": "data-0000.npz", "model": "model-0000.pt"}))
    buf = io.BytesIO()
    np.savez(buf, z=np.zeros((10, 4)))
    (ck / "data-0000.npz").write_bytes(buf.getvalue()[:30])
    rc, _, err = run_main(["train", "--case", "seed", "--budget", "100", "--quiet", "--no-baseline",
                           "--out", tmp_path / "o"])
    assert_one_line_error(rc, err, "data-0000.npz")
