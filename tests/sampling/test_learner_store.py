"""The learner with a labelled-data store: every label goes to the store, a rerun with the same
seed gives the same labels and (nearly) the same model, and a run stopped in the middle of a round
resumes from checkpoint and store with nothing labelled twice and the same labels at the end."""

from __future__ import annotations

import numpy as np
import pytest

import zarr  # noqa: E402,F401  a dependency: a broken install fails, not skips

from sampling import ActiveLearner  # noqa: E402
from sampling.store import STORE_SOURCES, LabelStore  # noqa: E402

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
    assert np.max(np.abs(model.predict_proba(z) - model2.predict_proba(z))) <= 1e-5


class _Stop(Exception):
    pass


def test_stopped_mid_round_resumes_from_store(first, system, template, tmp_path, monkeypatch):
    _, _, data = first
    path, work = tmp_path / "s.zarr", tmp_path / "ckpt"
    real_fit = ActiveLearner._fit
    fits = []

    def fit_then_die(self, model, z, y, warm, **options):
        fits.append(len(z))
        if len(fits) == 3:  # round 2 has labelled its batch (in the store), not yet checkpointed
            raise _Stop
        return real_fit(self, model, z, y, warm, **options)

    monkeypatch.setattr(ActiveLearner, "_fit", fit_then_die)
    with _store(path, system) as st, pytest.raises(_Stop):
        _run(system, template, st, workdir=work)
    with LabelStore(path, "run", mode="r") as st:
        before = st.read()
    assert before.round.max() == 2
    monkeypatch.setattr(ActiveLearner, "_fit", real_fit)
    simulated = []
    import sampling.learner as learner_mod

    real_label = learner_mod.label_details

    def counting(system_, z, *a, **k):
        simulated.append(len(z))
        return real_label(system_, z, *a, **k)

    monkeypatch.setattr(learner_mod, "label_details", counting)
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
