"""Running the ``roa`` command inside a test: captured output, the one-line error check, a small training run.

Importable from every test module (pytest puts ``tests/`` on the path with ``tests/conftest.py``).
"""

import contextlib
import io

import pytest

from sampling.cli import main


def run_main(argv):
    """``(exit code, stdout, stderr)`` of ``roa argv`` run in this process."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def assert_one_line_error(rc, err, *fragments):
    """Exit code 2 and one ``roa: error:`` line holding every fragment, no traceback."""
    assert rc == 2
    assert err.startswith("roa: error:"), err
    assert err.strip().count("\n") == 0, err
    assert "Traceback" not in err
    for f in fragments:
        assert f in err, (f, err)


def small_training_run(argv, *, n_val, n_val_band, pool_size, n_seed, steps, crossings=20):
    """``run_main(argv)`` of a ``roa train`` with small validation sets, pools and band test sets
    (``crossings`` of them where roa train asks for more)."""
    import sampling.learner as learner_mod
    import sampling.metrics as metrics_mod

    init = learner_mod.ActiveLearner.__init__
    band = learner_mod.band_test_set

    def small_init(self, *args, **kwargs):
        init(self, *args, **{**kwargs, "n_val": n_val, "n_val_band": n_val_band, "pool_size": pool_size,
                              "band_crossings": min(crossings, kwargs.get("band_crossings") or crossings)})

    def small_band(*args, **kwargs):
        few = None if kwargs.get("crossings") is None else min(crossings, kwargs["crossings"])
        return band(*args, **{**kwargs, "n_seed": n_seed, "steps": steps, "crossings": few})

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(learner_mod.ActiveLearner, "__init__", small_init)
        mp.setattr(learner_mod, "band_test_set", small_band)
        mp.setattr(metrics_mod, "band_test_set", small_band)
        return run_main(argv)
