"""Labelling through executors: a 2-worker Dask LocalCluster and a process pool give the in-process
labels; a worker killed in the middle of a batch is replaced and the batch retried, nothing lost
or doubled; the --executor text is parsed with one-line errors."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import solvers
from sampling.executors import ExecutorSpec, open_executor, parse_executor
from solvers.ode.parallel import run_batches

import distributed  # noqa: E402,F401  a dependency: a broken install fails, not skips


@pytest.fixture(scope="module")
def system():
    return solvers.seed_system()


@pytest.fixture(scope="module")
def points(system):
    return np.random.default_rng(3).uniform(system.lower, system.upper, (600, system.dim))


@pytest.fixture(scope="module")
def client():
    with open_executor("dask=2") as c:
        yield c


def test_parse_executor():
    assert parse_executor("local") == ExecutorSpec("local")
    assert parse_executor("processes=3") == ExecutorSpec("processes", workers=3)
    assert parse_executor("dask") == ExecutorSpec("dask")
    assert parse_executor("dask=tcp://10.0.0.1:8786") == ExecutorSpec("dask", address="tcp://10.0.0.1:8786")
    for bad in ("", "gpu", "local=2", "processes=0", "processes=abc", "dask=", "dask=nohost"):
        with pytest.raises(ValueError) as e:
            parse_executor(bad)
        assert "\n" not in str(e.value)
    assert parse_executor("dask=host:8786").address == "host:8786"
    for bad, match in (("dask=tls://127.0.0.1:1", "needs TLS certificates"),
                       ("dask=inproc://192.168.1.1/1234/1", "lives inside one Python process"),
                       ("dask=:", "needs a scheduler address host:port"),
                       ("dask=-1", "needs a worker count 1 <= N <= 4096, got -1"),
                       ("processes=-2", "needs a worker count 1 <= N <= 4096"),
                       ("dask=tcp://host:99999", "port 1-65535"),
                       ("dask=http://host:80", "unknown scheme 'http'")):
        with pytest.raises(ValueError, match=match) as e:
            parse_executor(bad)
        assert "\n" not in str(e.value)


def test_local_cluster_gives_in_process_labels(system, points, client):
    here = solvers.label_details(system, points, batch_size=150)
    seen = []
    there = solvers.label_details(system, points, executor=client, batch_size=150, progress=seen.append)
    assert sorted(seen) == [150] * 4  # the progress counts labels, one call per finished batch
    np.testing.assert_array_equal(here.labels, there.labels)
    np.testing.assert_array_equal(here.status, there.status)
    np.testing.assert_array_equal(here.time_to_region, there.time_to_region)
    assert here.labels.any() and not here.labels.all()


class _KillOnce:
    """Label a batch, but the first time a batch is seen kill the worker process running it."""

    def __init__(self, work, marks: str, victim: float):
        self.work, self.marks, self.victim = work, marks, victim

    def __call__(self, z):
        if z[0, 0] == self.victim:
            mark = Path(self.marks) / "killed"
            if not mark.exists():
                mark.write_text(str(os.getpid()))
                os._exit(1)  # the worker dies mid-batch, as with SIGKILL or a lost node
        return self.work(z)


def test_worker_killed_mid_batch_is_retried(system, points, client, tmp_path):
    from solvers.region.runs import LabelRuns

    ell = solvers.lyapunov_ellipsoid(system)
    work = LabelRuns(system, ell, 2.25, "dopri5", 1e-5, 1e-5, None, 200_000)
    fn = _KillOnce(work, str(tmp_path), float(points[300, 0]))
    got = {}

    def take(lo, hi, res):
        assert lo not in got, "a batch was reported twice"
        got[lo] = res

    run_batches(fn, points, client, batch_size=150, on_result=take)
    assert (tmp_path / "killed").exists()  # the kill did happen
    assert sorted(got) == [0, 150, 300, 450]
    labels = np.concatenate([got[lo][0] for lo in sorted(got)])
    np.testing.assert_array_equal(labels, solvers.label(system, points))


@pytest.mark.slow
def test_process_pool_worker_killed_mid_batch_is_retried(system, points, tmp_path):
    """--executor processes=2: a killed worker breaks a plain pool for good; this one starts anew."""
    from solvers.region.runs import LabelRuns

    ell = solvers.lyapunov_ellipsoid(system)
    work = LabelRuns(system, ell, 2.25, "dopri5", 1e-5, 1e-5, None, 200_000)
    fn = _KillOnce(work, str(tmp_path), float(points[300, 0]))
    got = {}
    with open_executor("processes=2") as pool:
        run_batches(fn, points, pool, batch_size=150, on_result=lambda lo, hi, r: got.setdefault(lo, r))
        assert pool.restarts >= 1
    assert (tmp_path / "killed").exists() and sorted(got) == [0, 150, 300, 450]
    labels = np.concatenate([got[lo][0] for lo in sorted(got)])
    np.testing.assert_array_equal(labels, solvers.label(system, points))


def test_failing_task_retried_then_raised(points, tmp_path):
    log = tmp_path / "calls"

    first = tmp_path / "first"

    def flaky(z):  # runs from a pickled copy: it counts its calls in a file
        with open(log, "a") as fh:
            fh.write("x")
        try:  # exactly one call, whichever thread gets there first, fails (O_EXCL is atomic)
            os.close(os.open(first, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return z.sum(axis=1)
        raise RuntimeError("transient")

    out = {}
    with ThreadPoolExecutor(2) as ex:
        run_batches(flaky, points[:100], ex, batch_size=50, on_result=lambda lo, hi, r: out.update({lo: r}),
                    threads=None)
        assert sorted(out) == [0, 50] and len(log.read_text()) == 3
        np.testing.assert_array_equal(np.concatenate([out[0], out[50]]), points[:100].sum(axis=1))

        def broken(z):
            raise RuntimeError("always")

        with pytest.raises(RuntimeError, match="failed 3 times"):
            run_batches(broken, points[:100], ex, batch_size=50, on_result=lambda *a: None, retries=2,
                        threads=None)


@pytest.mark.slow
def test_process_pool_and_reverse_runs(system, points, client):
    with open_executor("processes=2") as pool:
        a = solvers.label_details(system, points[:200], executor=pool, batch_size=50)
    np.testing.assert_array_equal(a.labels, solvers.label(system, points[:200]))
    here = solvers.reverse_time_tlroa(system, 2.25, 24, n_samples=4)
    there = solvers.reverse_time_tlroa(system, 2.25, 24, n_samples=4, executor=client, batch_size=6)
    np.testing.assert_array_equal(here.interior_index, there.interior_index)
    np.testing.assert_array_equal(here.status, there.status)
    # batches of other sizes step the integrator through other kernels: rounding-level differences
    np.testing.assert_allclose(here.interior, there.interior, rtol=0, atol=1e-8)


@pytest.mark.slow
def test_study_on_a_local_cluster_gives_the_same_table(client, tmp_path):
    """A plant family (its coefficients, its per-member ellipsoids) travels to the workers and back."""
    p = tmp_path / "s.toml"
    p.write_text('[clearing]\nt_max = 1.2\nresolution = 0.2\ntol = 1e-3\nhorizon = 4.0\n[[vary]]\nfield = "converter.kp"\nvalues = [0.02, 0.03]\n')
    here = solvers.study(p)
    there = solvers.study(p, executor=client)
    for k, col in here.columns.items():
        if col.dtype == object:
            assert list(col) == list(there.columns[k]), k
        else:
            np.testing.assert_array_equal(col, there.columns[k], err_msg=k)
    assert np.all(np.isfinite(here.columns["cct"]))
