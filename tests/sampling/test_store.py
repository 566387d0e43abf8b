"""The labelled-data store: atomic appends that survive SIGKILL, a writer lock, plain-zarr reading,
resume of an active-learning run from it, and damaged or foreign stores refused in one line."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import zarr  # noqa: E402  a dependency: a broken install fails here, it does not skip

from sampling.store import LabelStore, StoreError  # noqa: E402

FP = "0123456789abcdef"


def _rows(i: int, k: int = 64) -> np.ndarray:
    """The deterministic points of append number ``i``."""
    return np.random.default_rng(i).normal(size=(k, 4))


def test_append_read_and_plain_zarr(tmp_path):
    path = tmp_path / "s.zarr"
    with LabelStore(path, "run", fingerprint=FP, dim=4, attrs={"seed": 1}) as st:
        for i in range(3):
            st.append(_rows(i), np.arange(64) % 2 == 0, kind="tlroa", horizon=2.25, source="acquired", round=i,
                      time_to_region=np.full(64, 0.5), status=np.zeros(64, np.int8))
        assert st.rows == 192
        found, row = st.lookup(np.vstack([_rows(1)[:2], np.ones((1, 4))]))
        assert found.tolist() == [True, True, False] and row[:2].tolist() == [64, 65]
    g = zarr.open_group(str(path), mode="r")["run"]
    n = g.attrs["rows"]
    np.testing.assert_array_equal(g["z"][:n], np.vstack([_rows(i) for i in range(3)]))
    assert g["round"][:n].tolist() == [0] * 64 + [1] * 64 + [2] * 64
    assert g.attrs["fingerprint"] == FP and g.attrs["seed"] == 1


def test_lookup_reuses_only_rows_that_answer_the_question(tmp_path):
    """Stable at 2.25 s answers "within 10 s" but not "within 1 s"; unstable at 2.25 s the converse; kinds apart."""
    with LabelStore(tmp_path / "s.zarr", "run", fingerprint=FP, dim=4) as st:
        z = _rows(0, 4)
        st.append(z, np.array([True, False, True, False]), kind="tlroa", horizon=2.25, source="acquired")
        assert st.lookup(z, kind="tlroa", horizon=2.25)[0].tolist() == [True] * 4
        assert st.lookup(z, kind="tlroa", horizon=1.0)[0].tolist() == [False, True, False, True]
        assert st.lookup(z, kind="tlroa", horizon=10.0)[0].tolist() == [True, False, True, False]
        assert not st.lookup(z, kind="roa", horizon=2.25)[0].any()
        st.append(z[:1], np.array([False]), kind="tlroa", horizon=1.0, source="acquired")   # a second row, same z
        found, row = st.lookup(z[:1], kind="tlroa", horizon=0.5)
        assert found.tolist() == [True] and row.tolist() == [4]
        with pytest.raises(ValueError, match="give both kind and horizon"):
            st.lookup(z, kind="tlroa")


def test_a_run_at_another_horizon_on_the_same_store_simulates_anew(tmp_path):
    """The issue's case: one store, two horizons, the same run name: no label of the first is taken by the second."""
    import solvers
    from sampling.learner import ActiveLearner
    from surrogate import StabilitySurrogate

    system = solvers.seed_system()
    z = np.random.default_rng(3).uniform(system.lower, system.upper, (40, 4))
    with LabelStore(tmp_path / "s.zarr", "run", fingerprint=system.fingerprint, dim=4) as st:
        learners = [ActiveLearner(system, StabilitySurrogate(system), horizon=h, store=st, progress=False)
                    for h in (2.25, 0.05)]
        y_long = learners[0].label_fn(z)
        y_short = learners[1].label_fn(z)
        assert st.rows == 40 + int(y_long.sum())  # the stable ones were simulated again at 0.05 s
    np.testing.assert_array_equal(y_short, solvers.label(system, z, horizon=0.05))
    assert y_long.any() and not y_short.any()


def test_second_writer_refused(tmp_path):
    path = tmp_path / "s.zarr"
    first = LabelStore(path, "run", fingerprint=FP, dim=4)
    first.append(_rows(0), np.ones(64, bool), kind="roa", horizon=10.0, source="uniform")
    with pytest.raises(StoreError, match="being written by another run") as e:
        LabelStore(path, "run", fingerprint=FP, dim=4)
    assert "\n" not in str(e.value)
    # a reader is not refused, and the first writer goes on unharmed
    assert len(LabelStore(path, "run", mode="r").read()) == 64
    first.append(_rows(1), np.ones(64, bool), kind="roa", horizon=10.0, source="uniform")
    first.close()
    with LabelStore(path, "run", fingerprint=FP, dim=4) as again:
        assert again.rows == 128


def test_second_writer_process_refused(tmp_path):
    path = tmp_path / "s.zarr"
    with LabelStore(path, "run", fingerprint=FP, dim=4):
        code = f"from sampling.store import LabelStore; LabelStore({str(path)!r}, 'run', fingerprint={FP!r}, dim=4)"
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
        assert p.returncode != 0 and "being written by another run" in p.stderr


_WRITER = textwrap.dedent("""
    import sys, numpy as np
    from sampling.store import LabelStore
    st = LabelStore(sys.argv[1], "run", fingerprint="{fp}", dim=4)
    i = st.rows // 64
    while True:
        z = np.random.default_rng(i).normal(size=(64, 4))
        st.append(z, z[:, 0] > 0, kind="tlroa", horizon=2.25, source="acquired", round=i)
        print(st.rows, flush=True)
        i += 1
""").format(fp=FP)


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.017])
def test_sigkill_during_appends_keeps_every_committed_row(tmp_path, delay):
    path = tmp_path / "s.zarr"
    script = tmp_path / "writer.py"
    script.write_text(_WRITER)
    committed = 0
    for attempt in range(2):  # killed, then killed again after resuming from the store
        p = subprocess.Popen([sys.executable, str(script), str(path)], stdout=subprocess.PIPE, text=True,
                             env={**os.environ, "OMP_NUM_THREADS": "1"})
        seen = 0
        while seen < committed + 3 * 64:
            line = p.stdout.readline()
            assert line, "the writer ended early"
            seen = int(line)
        time.sleep(delay)  # land the kill somewhere inside a later append
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
        with LabelStore(path, "run", fingerprint=FP, dim=4) as st:  # opens, cuts any half-written rows
            assert st.rows >= seen and st.rows % 64 == 0
            data = st.read()
            for k in range(st.rows // 64):
                np.testing.assert_array_equal(data.z[64 * k:64 * (k + 1)], _rows(k))
                assert data.round[64 * k] == k
            committed = st.rows
        g = zarr.open_group(str(path), mode="r")["run"]
        assert all(g[name].shape[0] == committed for name in ("z", "label", "status", "source"))


def test_foreign_and_damaged_stores(tmp_path):
    path = tmp_path / "s.zarr"
    with LabelStore(path, "run", fingerprint=FP, dim=4) as st:
        st.append(_rows(0), np.ones(64, bool), kind="tlroa", horizon=2.25, source="uniform")
    with pytest.raises(StoreError, match="labels of system"):
        LabelStore(path, "run", fingerprint="ffffffffffffffff", dim=4)
    with pytest.raises(StoreError, match="has dim"):
        LabelStore(path, "run", fingerprint=FP, dim=6)
    with pytest.raises(StoreError, match="no run 'other'"):
        LabelStore(path, "other", mode="r")
    with pytest.raises(StoreError, match="not a labelled-data store"):
        LabelStore(tmp_path / "nothing", "run", mode="r")
    chunk = next(p for p in (path / "run" / "z").rglob("*") if p.is_file() and p.name != "zarr.json")
    chunk.write_bytes(chunk.read_bytes()[:7])  # a truncated chunk
    with pytest.raises(StoreError, match="damaged chunk") as e:
        LabelStore(path, "run", mode="r").read()
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("name", ["label", "source", "z", "kind"])
def test_a_missing_chunk_is_an_error_not_data(tmp_path, name):
    """A deleted chunk file would read as fill values (all unstable, all 'uniform'): it is a one-line error."""
    import shutil

    path = tmp_path / "s.zarr"
    with LabelStore(path, "run", fingerprint=FP, dim=4) as st:
        st.append(_rows(0, 100), np.zeros(100, bool), kind="tlroa", horizon=2.25, source="uniform")
        assert len(st.read()) == 100        # all-False labels, all-zero kinds and sources: still written
    chunk = path / "run" / name / "c" / "0"
    assert chunk.exists()
    (shutil.rmtree if chunk.is_dir() else os.remove)(chunk)
    with pytest.raises(StoreError, match=rf"chunk 0 of '{name}' \(rows 0-99\) is missing") as e:
        LabelStore(path, "run", mode="r").read()
    assert "\n" not in str(e.value)


def test_a_half_made_run_is_made_again(tmp_path):
    """Creation interrupted (a full disk, a kill) before the run's attributes: the next writer starts it afresh."""
    path = tmp_path / "s.zarr"
    root = zarr.open_group(str(path), mode="a", zarr_format=3)
    root.attrs.update({"format": "wpp-roa labels", "version": 1})
    g = root.create_group("run")
    g.create_array("z", shape=(0, 4), chunks=(8192, 4), dtype="float64")   # and then the disk was full
    with pytest.raises(StoreError, match="was never finished being created .* holds nothing"):
        LabelStore(path, "run", mode="r")
    with LabelStore(path, "run", fingerprint=FP, dim=4) as st:
        assert st.rows == 0
        st.append(_rows(0, 8), np.ones(8, bool), kind="tlroa", horizon=2.25, source="uniform")
    assert LabelStore(path, "run", mode="r").rows == 8


def test_a_store_that_is_a_used_directory_or_a_file_is_refused(tmp_path, monkeypatch):
    (tmp_path / "notes.txt").write_text("x")
    monkeypatch.chdir(tmp_path)
    for where in (".", tmp_path):
        with pytest.raises(StoreError, match="is a directory with other files in it, not a labelled-data store"):
            LabelStore(where, "run", fingerprint=FP, dim=4)
    with pytest.raises(StoreError, match="is a file, not a labelled-data store"):
        LabelStore(tmp_path / "notes.txt", "run", fingerprint=FP, dim=4)


def test_rows_of_strict_labels_are_not_reused_for_wrapped_ones(tmp_path):
    with LabelStore(tmp_path / "s.zarr", "run", fingerprint=FP, dim=4) as st:
        st.require_settings(modulo_period=False)
        st.append(_rows(0, 4), np.ones(4, bool), kind="roa", horizon=10.0, source="uniform")
        st.require_settings(modulo_period=False)
        with pytest.raises(StoreError, match="holds labels made with modulo_period = False, this run asks for True"):
            st.require_settings(modulo_period=True)


def test_outcomes_are_stored_and_a_run_made_before_them_reads_them_as_unknown(tmp_path):
    """Each row keeps why its run stopped; a run written before the outcome column reads -1 there, and
    its next writer adds the column without touching the rows it holds."""
    import shutil

    from solvers.ode.status import Outcome

    path = tmp_path / "s.zarr"
    codes = np.resize([int(Outcome.SETTLED), int(Outcome.POLE_SLIP), int(Outcome.STEP_LIMIT)], 64).astype(np.int8)
    with LabelStore(path, "run", fingerprint=FP, dim=4) as st:
        st.append(_rows(0), codes == int(Outcome.SETTLED), kind="roa", horizon=10.0, source="uniform", outcome=codes)
        st.append(_rows(1), np.zeros(64, bool), kind="roa", horizon=10.0, source="uniform")
    got = LabelStore(path, "run", mode="r").read()
    np.testing.assert_array_equal(got.outcome, np.r_[codes, np.full(64, -1)])
    # the same run as an older version wrote it: no outcome array
    shutil.rmtree(path / "run" / "outcome")
    old = LabelStore(path, "run", mode="r").read()
    assert (old.outcome == -1).all() and len(old) == 128
    np.testing.assert_array_equal(old.label, got.label)
    with LabelStore(path, "run") as st:
        st.append(_rows(2), np.ones(64, bool), kind="roa", horizon=10.0, source="uniform", outcome=codes)
    new = LabelStore(path, "run", mode="r").read()
    np.testing.assert_array_equal(new.outcome, np.r_[np.full(128, -1), codes])
    np.testing.assert_array_equal(new.z[:128], got.z)
