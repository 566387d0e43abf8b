"""Round checkpoints: atomic files, resume after a kill, refusal of a foreign checkpoint.

The system is the unit-disc system of ``test_learner.py`` (``z' = -z (1 - |z|^2)``).
"""

import json

import numpy as np
import pytest

from solvers import ODESystem
from solvers.region.labels import ROA_HORIZON
from surrogate import StabilitySurrogate
from sampling import ActiveLearner, RoundStore
from surrogate.files import atomic_savez, atomic_write_bytes, atomic_write_json


KW = dict(kind="roa", horizon=3.0, n_val=200, n_val_band=60, pool_size=512, patience=10)
BUDGET, BATCH = 300, 80  # round 0 uses 68 labels; a batch is at most half the labels so far


def faster_radial(t, x):
    r2 = (x * x).sum(1, keepdim=True)
    return -2 * x * (1 - r2)


def leftovers(d):
    """Temporary or hidden files an atomic write might leave behind."""
    return sorted(p.name for p in d.iterdir() if p.name.startswith(".") or p.suffix == ".tmp")


def round_files(d):
    return sorted(p.name for p in d.iterdir() if p.name.startswith(("data-", "model-")))


@pytest.fixture(scope="module")
def uninterrupted(system, template):
    learner = ActiveLearner(system, template, seed=0, **KW)
    model, history = learner.run(BUDGET, BATCH)
    return learner, model, history


class Killed(RuntimeError):
    pass


def kill_on_call(monkeypatch, owner, name, n):
    """Make ``owner.name`` raise Killed on its n-th call (1-based); earlier calls pass through."""
    orig = getattr(owner, name)
    calls = {"n": 0}

    def wrapper(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == n:
            raise Killed(f"simulated kill in {name}")
        return orig(*args, **kwargs)

    monkeypatch.setattr(owner, name, wrapper)
    return calls


# ---------------------------------------------------------------------- resume
def test_resume_with_larger_budget_continues(system, template, tmp_path):
    first = ActiveLearner(system, template, seed=0, workdir=tmp_path, **KW)
    _, h1 = first.run(150, BATCH)
    assert h1.rounds[-1]["labels_used"] == 150
    state1 = json.loads((tmp_path / "state.json").read_text())
    assert state1["round"] == len(h1.rounds) - 1 and state1["labels_used"] == 150

    second = ActiveLearner(system, template, seed=0, workdir=tmp_path, **KW)
    _, h2 = second.run(BUDGET, BATCH)
    assert h2.rounds[: len(h1.rounds)] == h1.rounds  # the earlier rounds, as recorded
    assert len(h2.rounds) > len(h1.rounds)
    assert h2.rounds[-1]["labels_used"] == BUDGET and h2.stopped == f"label budget of {BUDGET} spent"
    n = len(first.data_["z"])
    for k in ("z", "y", "source"):  # no labels lost or relabelled
        assert np.array_equal(second.data_[k][:n], first.data_[k])
    assert len(second.data_["z"]) > n
    for k in ("uniform", "band"):  # validation labelled once, reused
        assert np.array_equal(second.validation_[k].z, first.validation_[k].z)


def test_resume_after_finished_run_does_nothing_new(system, template, tmp_path):
    first = ActiveLearner(system, template, seed=0, workdir=tmp_path, **KW)
    m1, h1 = first.run(150, BATCH)
    again = ActiveLearner(system, template, seed=0, workdir=tmp_path, **KW)
    m2, h2 = again.run(150, BATCH)
    assert h2.rounds == h1.rounds and np.array_equal(again.data_["z"], first.data_["z"])
    z = np.random.default_rng(0).uniform(-1.5, 1.5, (200, 2))
    np.testing.assert_allclose(m2.stable_proba(z), m1.stable_proba(z), atol=1e-6)


def test_resumed_model_keeps_horizon_and_kind(system, template, tmp_path):
    ActiveLearner(system, template, seed=0, workdir=tmp_path, **KW).run(150, BATCH)
    model, _ = ActiveLearner(system, template, seed=0, workdir=tmp_path, **KW).run(BUDGET, BATCH)
    # a roa model records the horizon its labels answer (10 s), not the reverse runs' T
    assert model.horizon == ROA_HORIZON and model.kind == KW["kind"]
    assert model.metadata_["horizon"] == ROA_HORIZON and model.metadata_["kind"] == KW["kind"]


def test_kill_during_training_resumes_from_last_finished_round(system, template, tmp_path, monkeypatch,
                                                               uninterrupted):
    # the 3rd fit is round 2's: rounds 0 and 1 are checkpointed, round 2 dies after labelling
    kill_on_call(monkeypatch, ActiveLearner, "_fit", 3)
    with pytest.raises(Killed):
        ActiveLearner(system, template, seed=0, workdir=tmp_path, **KW).run(BUDGET, BATCH)
    monkeypatch.undo()

    state = json.loads((tmp_path / "state.json").read_text())
    assert state["round"] == 1 and len(state["history"]["rounds"]) == 2
    assert round_files(tmp_path) == ["data-0001.npz", "model-0001.pt"] and leftovers(tmp_path) == []
    st, data, model_path = RoundStore(tmp_path).load()
    assert len(data["z"]) == st["n_points"] == st["history"]["rounds"][-1]["n_points"]
    StabilitySurrogate.load(model_path, system=system)  # loads and belongs to this system

    learner = ActiveLearner(system, template, seed=0, workdir=tmp_path, **KW)
    _, history = learner.run(BUDGET, BATCH)
    assert history.rounds[:2] == state["history"]["rounds"]
    assert [r["round"] for r in history.rounds] == list(range(len(history.rounds)))
    # the resumed run is the run that was never interrupted: same points, same labels, same rounds
    ref, _, ref_hist = uninterrupted
    for k in ("z", "y", "source"):
        assert np.array_equal(learner.data_[k], ref.data_[k])
    assert [r["labels_used"] for r in history.rounds] == [r["labels_used"] for r in ref_hist.rounds]


def test_kill_while_saving_keeps_previous_round(system, template, tmp_path, monkeypatch):
    # the 3rd model save is round 2's: its data file is written, its model and state are not
    kill_on_call(monkeypatch, StabilitySurrogate, "save", 3)
    with pytest.raises(Killed):
        ActiveLearner(system, template, seed=0, workdir=tmp_path, **KW).run(BUDGET, BATCH)
    monkeypatch.undo()
    state = json.loads((tmp_path / "state.json").read_text())
    assert state["round"] == 1 and state["data"] == "data-0001.npz" and state["model"] == "model-0001.pt"
    assert leftovers(tmp_path) == []
    RoundStore(tmp_path).load()

    _, history = ActiveLearner(system, template, seed=0, workdir=tmp_path, **KW).run(BUDGET, BATCH)
    last = history.rounds[-1]["round"]
    assert history.rounds[-1]["labels_used"] == BUDGET
    assert round_files(tmp_path) == [f"data-{last:04d}.npz", f"model-{last:04d}.pt"]
    assert leftovers(tmp_path) == []


@pytest.fixture(scope="module")
def small_checkpoint(system, template, tmp_path_factory):
    d = tmp_path_factory.mktemp("ckpt")
    ActiveLearner(system, template, seed=0, workdir=d, kind="roa", horizon=3.0, n_val=60, n_val_band=40,
                  pool_size=128).run(50, 20)
    return d


@pytest.mark.parametrize("change, field", [
    (dict(seed=1), "seed"),
    (dict(kind="tlroa"), "kind"),
    (dict(horizon=2.0), "horizon"),
    (dict(system="other"), "fingerprint"),
    (dict(reverse_pool=50), "reverse_pool"),
    (dict(band_crossings=30), "band_crossings"),
])
def test_foreign_checkpoint_is_refused(system, template, small_checkpoint, change, field):
    kw = dict(system=system, seed=0, kind="roa", horizon=3.0, n_val=60, n_val_band=40, pool_size=128)
    kw.update(change)
    if kw["system"] == "other":
        kw["system"] = ODESystem(faster_radial, 2, [0, 0], [-1.5, -1.5], [1.5, 1.5], name="unit-disc")
    before = {p.name: p.read_bytes() for p in small_checkpoint.iterdir()}
    learner = ActiveLearner(kw.pop("system"), template, workdir=small_checkpoint, **kw)
    with pytest.raises(ValueError, match=rf"checkpoint in .* was made with {field} = "):
        learner.run(100, 20)
    assert {p.name: p.read_bytes() for p in small_checkpoint.iterdir()} == before  # untouched


def test_a_resume_with_another_batch_size_is_refused(system, template, small_checkpoint):
    """The rounds ran with batches of 20: a resume asking for 30 would write 30 to metrics.json, wrongly."""
    before = {p.name: p.read_bytes() for p in small_checkpoint.iterdir()}
    learner = ActiveLearner(system, template, workdir=small_checkpoint, seed=0, kind="roa", horizon=3.0, n_val=60,
                            n_val_band=40, pool_size=128)
    with pytest.raises(ValueError, match=r"checkpoint in .* was made with batch_size = 20, this run has 30"):
        learner.run(100, 30)
    assert {p.name: p.read_bytes() for p in small_checkpoint.iterdir()} == before


def test_a_roa_learner_labels_within_its_roa_horizon(system, template):
    """roa_horizon is the roa labels' horizon (the user's, never the 10 s default in its place); refused for tlroa."""
    learner = ActiveLearner(system, template, seed=0, kind="roa", horizon=3.0, roa_horizon=0.5, n_val=20,
                            n_val_band=10, pool_size=64)
    assert learner.label_horizon == 0.5
    z = np.array([[0.5, 0.0], [0.05, 0.0]])
    from solvers import label

    np.testing.assert_array_equal(learner.label_fn(z), label(system, z, horizon=0.5, kind="roa"))
    with pytest.raises(ValueError, match="roa_horizon .* is the label horizon of kind 'roa'"):
        ActiveLearner(system, template, kind="tlroa", roa_horizon=5.0)


# ---------------------------------------------------------------------- files
class FakeModel:
    def __init__(self, tag=b"model"):
        self.tag = tag

    def save(self, path):
        atomic_write_bytes(path, self.tag)


def test_round_store_keeps_only_latest_round(tmp_path):
    store = RoundStore(tmp_path / "w")
    assert not store.exists()
    for r in range(3):
        data = {"z": np.full((r + 2, 2), float(r)), "y": np.arange(r + 2) % 2 == 0}
        store.save({"round": r, "note": f"r{r}"}, data, FakeModel(b"m%d" % r))
    d = tmp_path / "w"
    assert store.exists()
    assert round_files(d) == ["data-0002.npz", "model-0002.pt"]
    assert leftovers(d) == []
    state, data, model_path = store.load()
    assert state["round"] == 2 and state["note"] == "r2"
    assert state["data"] == "data-0002.npz" and state["model"] == "model-0002.pt"
    np.testing.assert_array_equal(data["z"], np.full((4, 2), 2.0))
    np.testing.assert_array_equal(data["y"], [True, False, True, False])
    assert model_path == d / "model-0002.pt" and model_path.read_bytes() == b"m2"


def test_atomic_writes_round_trip_and_leave_no_temp_files(tmp_path):
    atomic_write_json(tmp_path / "a.json", {"b": [1, 2], "a": None})
    assert json.loads((tmp_path / "a.json").read_text()) == {"a": None, "b": [1, 2]}
    atomic_savez(tmp_path / "x.npz", z=np.eye(3), y=np.array([True, False]))
    with np.load(tmp_path / "x.npz") as f:
        np.testing.assert_array_equal(f["z"], np.eye(3))
        np.testing.assert_array_equal(f["y"], [True, False])
    atomic_write_bytes(tmp_path / "sub" / "c.bin", b"123")  # creates the directory
    assert (tmp_path / "sub" / "c.bin").read_bytes() == b"123"
    assert leftovers(tmp_path) == [] and leftovers(tmp_path / "sub") == []


def test_failed_atomic_write_keeps_old_file_and_no_temp(tmp_path):
    p = tmp_path / "f.bin"
    atomic_write_bytes(p, b"old")
    with pytest.raises(TypeError):
        atomic_write_bytes(p, "not bytes")  # fails while writing the temporary file
    assert p.read_bytes() == b"old"
    assert sorted(q.name for q in tmp_path.iterdir()) == ["f.bin"]


def test_failed_replace_keeps_old_file_and_no_temp(tmp_path, monkeypatch):
    import os

    p = tmp_path / "f.json"
    atomic_write_json(p, {"v": 1})

    def boom(src, dst):
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk gone"):
        atomic_write_json(p, {"v": 2})
    monkeypatch.undo()
    assert json.loads(p.read_text()) == {"v": 1}
    assert sorted(q.name for q in tmp_path.iterdir()) == ["f.json"]


@pytest.fixture
def saved_store(tmp_path):
    store = RoundStore(tmp_path)
    store.save({"round": 0}, {"z": np.zeros((3, 2))}, FakeModel())
    return store


def test_corrupt_state_json_is_a_clear_value_error(saved_store):
    text = saved_store.state_path.read_text()
    saved_store.state_path.write_text(text[: len(text) // 2])  # truncated JSON
    with pytest.raises(ValueError, match=r"checkpoint .*state\.json is unreadable"):
        saved_store.load()


def test_state_json_without_file_names_is_a_value_error(saved_store):
    saved_store.state_path.write_text(json.dumps({"round": 0}))
    with pytest.raises(ValueError, match="is unreadable"):
        saved_store.load()


def test_missing_data_file_is_a_value_error(saved_store):
    (saved_store.dir / "data-0000.npz").unlink()
    with pytest.raises(ValueError, match=r"checkpoint data .*data-0000\.npz is unreadable"):
        saved_store.load()


def test_truncated_data_file_is_a_value_error(saved_store):
    p = saved_store.dir / "data-0000.npz"
    p.write_bytes(p.read_bytes()[:40])
    with pytest.raises(ValueError, match="checkpoint data .* is unreadable"):
        saved_store.load()


def test_state_json_not_an_object_is_a_value_error(saved_store):
    saved_store.state_path.write_text("[]")
    with pytest.raises(ValueError, match="is unreadable"):
        saved_store.load()


def test_learner_refuses_corrupt_checkpoint(system, template, tmp_path):
    (tmp_path / "state.json").write_text('{"round": 1, "data": "data-00')
    learner = ActiveLearner(system, template, seed=0, workdir=tmp_path, **KW)
    with pytest.raises(ValueError, match="unreadable"):
        learner.run(100, 20)
    assert (tmp_path / "state.json").read_text() == '{"round": 1, "data": "data-00'  # not overwritten
