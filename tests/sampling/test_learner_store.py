"""The learner with a labelled-data store: every label goes to the store, a rerun with the same
seed gives the same labels and (nearly) the same model, and a run stopped in the middle of a round
resumes from checkpoint and store with nothing labelled twice and the same labels at the end."""

from __future__ import annotations

import numpy as np
import pytest

import zarr  # noqa: E402,F401  a dependency: a broken install fails, not skips

from sampling import ActiveLearner  # noqa: E402
from sampling.store import STORE_SOURCES, LabelStore  # noqa: E402
from surrogate import StabilitySurrogate  # noqa: E402

KW = dict(horizon=3.0, n_val=200, n_val_band=60, pool_size=512, kind="roa", seed=4)
BUDGET, BATCH = 200, 60


def _store(path, system):
    return LabelStore(path, "run", fingerprint=system.fingerprint, dim=system.dim)


def _run(system, template, store, workdir=None):
    learner = ActiveLearner(system, template, workdir=workdir, store=store, **KW)
    model, history = learner.run(label_budget=BUDGET, batch_size=BATCH)
    return learner, model


@pytest.fixture(scope="module")
def first(system, template, tmp_path_factory):
    with _store(tmp_path_factory.mktemp("a") / "s.zarr", system) as st:
        learner, model = _run(system, template, st)
        return learner, model, st.read()


def test_store_holds_every_label(first):
    learner, _, data = first
    train = np.isin(data.source, [STORE_SOURCES[s] for s in ("uniform", "acquired", "reverse")])
    # the learner's training data is exactly the store's training rows (same order)
    np.testing.assert_array_equal(np.sort(data.z[train], axis=0), np.sort(learner.data_["z"], axis=0))
    assert (data.source == STORE_SOURCES["validation"]).sum() >= 260
    assert len(np.unique(data.z, axis=0)) == len(data)  # nothing stored twice
    assert set(np.unique(data.round[data.source == STORE_SOURCES["acquired"]])) == set(range(1, data.round.max() + 1))


def test_same_seed_same_labels_and_model(first, system, template, tmp_path):
    learner, model, data = first
    with _store(tmp_path / "s.zarr", system) as st:
        again, model2 = _run(system, template, st)
        data2 = st.read()
    for k in ("z", "label", "source", "round", "time_to_region"):
        np.testing.assert_array_equal(getattr(data, k), getattr(data2, k))
    z = np.random.default_rng(9).uniform(-1.5, 1.5, (2000, 2))
    # one torch thread, same seeds: the fits agree to float32 rounding
    assert np.max(np.abs(model.stable_proba(z) - model2.stable_proba(z))) <= 1e-5


def _die_in_round_2(monkeypatch):
    """Make the learner stop in round 2 once its batch is labelled (in the store), not yet checkpointed;
    returns the real fit to put back."""
    real_fit = StabilitySurrogate.fit
    fits = []

    def fit_then_die(self, z, y, **options):
        fits.append(len(z))
        if len(fits) == 3:
            raise _Stop
        return real_fit(self, z, y, **options)

    monkeypatch.setattr(StabilitySurrogate, "fit", fit_then_die)
    return real_fit


class _Stop(Exception):
    pass


def test_stopped_mid_round_resumes_from_store(first, system, template, tmp_path, monkeypatch):
    _, _, data = first
    path, work = tmp_path / "s.zarr", tmp_path / "ckpt"
    real_fit = _die_in_round_2(monkeypatch)
    with _store(path, system) as st, pytest.raises(_Stop):
        _run(system, template, st, workdir=work)
    with LabelStore(path, "run", mode="r") as st:
        before = st.read()
    assert before.round.max() == 2
    monkeypatch.setattr(StabilitySurrogate, "fit", real_fit)
    simulated = []
    import sampling.oracle as oracle_mod

    real_label = oracle_mod.label_details

    def counting(system_, z, *a, **k):
        simulated.append(len(z))
        return real_label(system_, z, *a, **k)

    monkeypatch.setattr(oracle_mod, "label_details", counting)
    with _store(path, system) as st:
        learner, _ = _run(system, template, st, workdir=work)
        after = st.read()
    # every label written before the stop is there, first and unchanged
    for k in ("z", "label", "source", "round"):
        np.testing.assert_array_equal(getattr(after, k)[: len(before)], getattr(before, k))
    # round 2's batch was read back, not simulated again; the run ends with the uninterrupted labels
    assert sum(simulated) == (after.source[len(before):] != STORE_SOURCES["reverse"]).sum()
    for k in ("z", "label", "source", "round"):
        np.testing.assert_array_equal(np.sort(getattr(after, k), axis=0), np.sort(getattr(data, k), axis=0))


ALONG = (0.05, 0.2)


def _run_along(system, template, store, workdir=None):
    learner = ActiveLearner(system, template, workdir=workdir, store=store, along=ALONG, **KW)
    learner.run(label_budget=BUDGET, batch_size=BATCH)
    return learner


def test_states_passed_along_the_runs_are_training_data_and_stored(system, template, tmp_path):
    with _store(tmp_path / "s.zarr", system) as st:
        learner = _run_along(system, template, st)
        data = st.read()
    src = learner.data_["source"]
    along = src == STORE_SOURCES["along"]
    n_runs = int(((src == STORE_SOURCES["uniform"]) | (src == STORE_SOURCES["acquired"])).sum())
    assert 0 < along.sum() <= len(ALONG) * n_runs
    # they count nothing against the budget, which counts simulations
    assert learner.data_["z"].shape[0] > BUDGET
    # exact labels of the unit disc (|z| < 1 settles): the states passed keep their side
    z, y = learner.data_["z"][along], learner.data_["y"][along]
    np.testing.assert_array_equal(y, np.linalg.norm(z, axis=1) < 1)
    assert np.all(np.abs(z) <= 1.5)  # inside the domain only
    stored = data.select("along")
    assert len(stored.label) == along.sum()
    np.testing.assert_array_equal(np.sort(stored.z, axis=0), np.sort(z, axis=0))


def test_a_run_with_along_labels_resumes_to_the_same_data(system, template, tmp_path, monkeypatch):
    with _store(tmp_path / "a.zarr", system) as st:
        whole = _run_along(system, template, st)
        whole_rows = st.read()
    path, work = tmp_path / "s.zarr", tmp_path / "ckpt"
    real_fit = _die_in_round_2(monkeypatch)
    with _store(path, system) as st, pytest.raises(_Stop):
        _run_along(system, template, st, workdir=work)
    monkeypatch.setattr(StabilitySurrogate, "fit", real_fit)
    with _store(path, system) as st:
        resumed = _run_along(system, template, st, workdir=work)
        rows = st.read()
    for k in ("z", "y", "source"):
        np.testing.assert_array_equal(resumed.data_[k], whole.data_[k])
    # nothing stored twice: the same rows as the uninterrupted run's
    assert len(rows.label) == len(whole_rows.label)
    np.testing.assert_array_equal(np.sort(rows.z, axis=0), np.sort(whole_rows.z, axis=0))


def test_a_checkpoint_without_along_does_not_resume_with_it(system, template, tmp_path):
    work = tmp_path / "ckpt"
    learner = ActiveLearner(system, template, workdir=work, **KW)
    learner.run(label_budget=BUDGET, batch_size=BATCH, max_rounds=1)
    with pytest.raises(ValueError, match="along"):
        ActiveLearner(system, template, workdir=work, along=ALONG, **KW).run(label_budget=BUDGET, batch_size=BATCH)
