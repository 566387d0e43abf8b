"""``fit_from_store``: the horizon a refitted model records, and rows that decide no label."""

from types import SimpleNamespace

import numpy as np

from sampling.refit import fit_from_store, label_rows
from sampling.store import LabelStore
from solvers import ODESystem, Status
from solvers.region.labels import ROA_HORIZON


def _disc():
    """x' = -x (1 - |x|^2): the unit disc settles, the rest diverges."""
    return ODESystem(lambda t, x: -x * (1 - (x * x).sum(-1, keepdim=True)), 2, [0.0, 0.0], [-2.0, -2.0], [2.0, 2.0],
                     name="disc")


def _store(path, s, status=None):
    rng = np.random.default_rng(0)
    with LabelStore(path, "run", fingerprint=s.fingerprint, dim=2) as st:
        for source, n in (("uniform", 200), ("validation", 100)):
            z = rng.uniform(s.lower, s.upper, (n, 2))
            y = (z * z).sum(1) < 1
            st.append(z, y, kind="roa", horizon=ROA_HORIZON, source=source, round=0,
                      status=np.full(n, int(Status.EVENT)) if status is None else status(n))
        return st.read()


def test_a_refitted_roa_model_records_the_horizon_its_labels_answer(tmp_path, recwarn):
    s = _disc()
    data = _store(tmp_path / "a.zarr", s)
    model, _ = fit_from_store(data, s, kind="roa", horizon=2.25, epochs=2, hidden=(8,), lookahead=None)
    assert model.kind == "roa" and model.horizon == ROA_HORIZON  # not the TLRoA's 2.25 s


def test_rows_whose_runs_ended_numerically_answer_nothing(tmp_path):
    s = _disc()
    data = _store(tmp_path / "b.zarr", s,
                  status=lambda n: np.where(np.arange(n) % 4 == 0, int(Status.MAX_STEPS), int(Status.EVENT)))
    rows = label_rows(data, "roa", ROA_HORIZON)
    assert not rows[data.status == int(Status.MAX_STEPS)].any() and rows[data.status == int(Status.EVENT)].all()
    _, summary = fit_from_store(data, s, kind="roa", horizon=2.25, epochs=2, hidden=(8,), lookahead=None)
    assert summary["training_rows"] == 150 and summary["validation_rows"] == 75


def test_a_stored_run_brings_the_initial_region_its_labels_used(tmp_path, monkeypatch):
    """open_store_run gives the run's initial region at its case's level, and fit_from_store hands it to the
    screen's reverse-time band (not a region rebuilt at the default level)."""
    import sampling.refit as refit
    from sampling.refit import open_store_run
    from solvers import PlantSystem, save_case, seed_case

    case = seed_case().with_(level=2e-3, name="wider")
    path = tmp_path / "wider.toml"
    save_case(case, path)
    system = PlantSystem(case)
    with LabelStore(tmp_path / "s.zarr", "run", fingerprint=system.fingerprint, dim=4,
                    attrs={"case": str(path), "system": "pre-fault", "kind": "tlroa", "horizon": 2.25}) as st:
        rng = np.random.default_rng(0)
        z = rng.uniform(system.lower, system.upper, (300, 4))
        st.append(z, np.arange(300) % 3 == 0, kind="tlroa", horizon=2.25, source="uniform", round=0)
    r = open_store_run(tmp_path / "s.zarr")
    assert r.ellipsoid.level == 2e-3 and r.system.fingerprint == system.fingerprint
    seen = []
    monkeypatch.setattr(refit, "add_screen", lambda *a, **k: seen.append(k["ellipsoid"]) or SimpleNamespace(record={}))
    fit_from_store(r.store.read(), r.system, kind="tlroa", horizon=2.25, epochs=1, hidden=(4,), lookahead=0.1,
                   ellipsoid=r.ellipsoid)
    assert seen == [r.ellipsoid]
