"""``roa train --system post-fault``, ``roa tlroa --system post-fault`` and ``roa cct``.

The post-fault surrogate is trained once per module on a tiny budget (the learner's validation
and pool sizes cut as in tests/sampling/test_cli.py); what is checked is the plumbing: the saved
model belongs to the post-fault plant and ``roa cct``, ``roa query`` and ``roa slice`` take it.
"""

import json

import numpy as np
import pytest
from roa_cli import assert_one_line_error, run_main, small_training_run

from sampling.systems import system_for_case, system_for_model
from solvers import PlantSystem, fault_scenario, save_case, seed_case
from surrogate import StabilitySurrogate

BUDGET, BATCH = 80, 40


@pytest.fixture(scope="module")
def post():
    return fault_scenario(seed_case()).post_fault


@pytest.fixture(scope="module")
def no_fault_case(tmp_path_factory):
    path = tmp_path_factory.mktemp("case") / "nofault.toml"
    save_case(seed_case().with_(fault=None, name="nofault"), path)
    return path


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("post")
    rc, stdout, stderr = small_training_run([
        "train", "--case", "seed", "--system", "post-fault", "--budget", BUDGET, "--batch-size", BATCH,
        "--test-points", 60, "--final-epochs", 20, "--no-baseline", "--quiet", "--out", out,
    ], n_val=120, n_val_band=40, pool_size=512, n_seed=120, steps=3)
    assert rc == 0, stderr
    return out, stdout


@pytest.mark.slow
def test_train_post_fault_saves_a_model_of_the_post_fault_plant(trained, post):
    out, stdout = trained
    m = json.loads((out / "metrics.json").read_text())
    assert m["system"] == "post-fault" and m["kind"] == "roa" and m["fingerprint"] == post.fingerprint
    assert m["fingerprint"] != PlantSystem(seed_case()).fingerprint
    model = StabilitySurrogate.load(out / "model.pt", system=post)   # raises on another fingerprint
    assert model.kind == "roa"
    np.testing.assert_allclose(model.upper_[0::2] - model.lower_[0::2], 6 * np.pi)   # the wide domain
    # the model's system is found from its record and from --case seed
    for case in (None, "seed"):
        assert system_for_model(model.metadata_, case).fingerprint == post.fingerprint
    assert stdout.startswith("case seed:")


def test_fit_refits_a_post_fault_roa_store(trained, post, tmp_path):
    """``roa fit`` builds the post-fault plant the run recorded and trains on its 10 s forward rows."""
    out, _ = trained
    from sampling.refit import TRAINING_SOURCES
    from sampling.store import STORE_SOURCES, LabelStore

    run, = LabelStore.runs(out / "labels.zarr")
    data = LabelStore(out / "labels.zarr", run, mode="r").read()
    n_train = int(np.isin(data.source, [STORE_SOURCES[s] for s in TRAINING_SOURCES]).sum())
    assert set(TRAINING_SOURCES) == {"uniform", "reverse", "acquired", "along"}
    assert set(np.unique(data.horizon[data.source == 0])) == {10.0}
    rc, stdout, stderr = run_main(["fit", out / "labels.zarr", "--epochs", 5, "--out", tmp_path / "refit"])
    assert rc == 0, stderr
    m = json.loads((tmp_path / "refit" / "metrics.json").read_text())
    assert m["system"] == "post-fault" and m["kind"] == "roa" and m["fingerprint"] == post.fingerprint
    assert m["training_rows"] == n_train      # every training row answers "settles within 10 s"
    StabilitySurrogate.load(tmp_path / "refit" / "model.pt", system=post)


def test_label_rows_keep_what_answers_the_horizon():
    """Stable at 2.25 s is stable at 10 s; unstable at 10 s is unstable at 2.25 s; not the converse."""
    from sampling.refit import label_rows
    from sampling.store import StoredLabels

    n = 4
    data = StoredLabels(z=np.zeros((n, 4)), label=np.array([True, False, True, False]),
                        kind=np.array([1, 1, 1, 1], np.int8), horizon=np.array([2.25, 2.25, 10.0, 10.0]),
                        time_to_region=np.full(n, np.inf), status=np.zeros(n, np.int8), round=np.zeros(n, np.int32),
                        source=np.zeros(n, np.int8), outcome=np.full(n, -1, np.int8))
    assert label_rows(data, "roa", 10.0).tolist() == [True, False, True, True]
    assert label_rows(data, "roa", 2.25).tolist() == [True, True, False, True]
    assert label_rows(data, "tlroa", 2.25).tolist() == [False] * 4


def test_train_post_fault_is_the_commands_pipeline(tmp_path, post, monkeypatch):
    """From Python the same pipeline as ``roa train --system post-fault``: calibrated, tested, same files."""
    from sampling import cct, training

    seen = {}

    def spy(system, ellipsoid, **kw):
        seen.update(kw, system=system)
        raise RuntimeError("stop")

    monkeypatch.setattr(training, "train_system", spy)
    with pytest.raises(RuntimeError, match="stop"):
        cct.train_post_fault(seed_case(), tmp_path / "p", budget=100)
    assert seen["system"].fingerprint == post.fingerprint and seen["kind"] == "roa" and seen["budget"] == 100
    assert seen["out"] == tmp_path / "p" and seen["store_attrs"]["system"] == "post-fault"


def test_query_and_slice_take_the_post_fault_model(trained, post, tmp_path):
    out, _ = trained
    pts = tmp_path / "p.npy"
    np.save(pts, np.vstack([post.z0, post.z0 + 0.1]))
    rc, stdout, stderr = run_main(["query", out / "model.pt", pts])
    assert rc == 0, stderr
    assert stdout.splitlines()[0].endswith("p_stable,uncertainty,stable,stage") and len(stdout.splitlines()) == 3
    rc, stdout, stderr = run_main(["slice", out / "model.pt", "--normal", "1,0,1,0", "--intercept",
                                   float(post.z0[0] + post.z0[2]), "--resolution", 8, "--n-verify", 1,
                                   "--case", "seed", "--out", tmp_path / "s.png"])
    assert rc == 0, stderr
    assert (tmp_path / "s.png").stat().st_size > 0


@pytest.mark.slow
def test_cct_prints_windows_and_writes_figures(trained, tmp_path):
    out, _ = trained
    rc, stdout, stderr = run_main(["cct", "--case", "seed", "--model", out / "model.pt", "--t-max", 0.3,
                                   "--verify", "--resolution", 0.1, "--out", tmp_path / "cct"])
    assert rc == 0, stderr
    assert "surrogate estimate (seed)" in stdout and "ground truth:" in stdout
    # the seed CCT is 738.2 ms: the ground truth is stable for every clearing time up to 300 ms
    assert "stable for every clearing time up to t_max = 300.0 ms" in stdout
    for name in ("fault_trajectory.png", "clearing_traces.png", "cct.txt"):
        assert (tmp_path / "cct" / name).stat().st_size > 0, name
    assert (tmp_path / "cct" / "cct.txt").read_text().strip() in stdout
    # the ground-truth scan on a process pool prints the same windows
    rc, pooled, stderr = run_main(["cct", "--case", "seed", "--model", out / "model.pt", "--t-max", 0.3,
                                   "--verify", "--resolution", 0.1, "--executor", "processes=2"])
    assert rc == 0, stderr
    truth = stdout[stdout.index("ground truth:"):].splitlines()[:3]
    assert pooled[pooled.index("ground truth:"):].splitlines()[:3] == truth


def test_tlroa_post_fault(tmp_path, post):
    out = tmp_path / "tl"
    rc, stdout, stderr = run_main(["tlroa", "--case", "seed", "--system", "post-fault", "--n-initial", 8,
                                   "--samples", 2, "--horizon", 1.0, "--out", out])
    assert rc == 0, stderr
    s = json.loads((out / "tlroa.json").read_text())
    assert s["system"] == "post-fault" and s["fingerprint"] == post.fingerprint and s["runs"] == 8
    assert s["boundary_points"] > 0 and (out / "tlroa.png").stat().st_size > 0


def test_errors_are_one_line(trained, no_fault_case, tmp_path):
    out, _ = trained
    for argv in (["cct", "--case", no_fault_case, "--model", out / "model.pt"],
                 ["train", "--case", no_fault_case, "--system", "post-fault", "--out", tmp_path / "t"],
                 ["tlroa", "--case", no_fault_case, "--system", "post-fault", "--out", tmp_path / "l"]):
        assert_one_line_error(*run_main(argv)[::2], "fault: case 'nofault' has no [fault] table")
    rc, _, err = run_main(["cct", "--model", out / "model.pt", "--t-max", -1])
    assert_one_line_error(rc, err, "t_max must be positive")
    rc, _, err = run_main(["cct", "--model", out / "model.pt", "--t-max", 0.1, "--resolution", 0.2, "--verify"])
    assert_one_line_error(rc, err, "resolution (0.2 s) must not exceed t_max (0.1 s)")
    rc, _, err = run_main(["cct", "--model", tmp_path / "missing.pt"])
    assert_one_line_error(rc, err, "missing.pt", "no such file")
    rc, _, err = run_main(["cct", "--model", out / "model.pt", "--executor", "threads"])
    assert_one_line_error(rc, err, "--executor")
    rc, _, err = run_main(["train", "--system", "during-fault", "--out", tmp_path / "x"])
    assert_one_line_error(rc, err, "--system", "during-fault")


def test_cct_refuses_a_pre_fault_model(tmp_path):
    plant, _ = system_for_case(seed_case(), "pre-fault")
    rng = np.random.default_rng(0)
    z = rng.uniform(plant.lower, plant.upper, (64, plant.dim))
    m = StabilitySurrogate(plant, hidden=(4,), n_members=2, epochs=2, seed=0).fit(z, z[:, 1] > 0)
    m.save(tmp_path / "pre.pt")
    rc, _, err = run_main(["cct", "--case", "seed", "--model", tmp_path / "pre.pt"])
    assert_one_line_error(rc, err, f"trained for system fingerprint {plant.fingerprint}",
                          "not for the post-fault plant", "--system post-fault")
