"""scikit-learn's estimator protocol without importing scikit-learn: parameters, clone, fitted checks, start-up."""

import subprocess
import sys

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.utils.validation import check_is_fitted

from surrogate import BasinSurrogate, NotFittedError, StabilitySurrogate


def test_parameters_read_back_change_and_clone_as_scikit_learn_does():
    m = StabilitySurrogate(lower=[0.0, 0.0], upper=[1.0, 2.0], epochs=7, hidden=(8,))
    params = m.get_params()
    assert params["epochs"] == 7 and params["hidden"] == (8,) and params["system"] is None
    assert sorted(params) == StabilitySurrogate._get_param_names()
    assert m.set_params(epochs=3, lr=0.5) is m and (m.epochs, m.lr) == (3, 0.5)
    c = clone(m)
    assert type(c) is StabilitySurrogate and c is not m and c.get_params() == m.get_params()
    with pytest.raises(ValueError, match=r"invalid parameter 'widths' for estimator StabilitySurrogate; its "
                                         r"parameters are \[.*'epochs'"):
        m.set_params(widths=3)
    assert repr(m) == "StabilitySurrogate(epochs=3, hidden=(8,), lower=[0.0, 0.0], lr=0.5, upper=[1.0, 2.0])"


def test_fitted_or_not_as_check_is_fitted_reads_it():
    m = BasinSurrogate(lower=[-1.0, -1.0], upper=[1.0, 1.0], epochs=5)
    with pytest.raises(Exception, match="not fitted"):
        check_is_fitted(m)
    with pytest.raises(NotFittedError):
        m.predict_proba(np.zeros((1, 2)))
    assert issubclass(NotFittedError, ValueError) and issubclass(NotFittedError, AttributeError)
    z = np.random.default_rng(0).uniform(-1, 1, (60, 2))
    check_is_fitted(m.fit(z, np.where(z[:, 0] > 0, "right", "left")))


def test_a_command_starts_without_scikit_learn_or_the_heavy_parts_of_scipy():
    """The command line (every command's module, as ``roa`` builds its parser) and the surrogates import
    none of these: scikit-learn brings scipy.stats, a second of start-up, and scipy.special, .optimize
    and .ndimage took half a second of ``roa query``'s 5 s at d = 12, scipy.linalg 0.2 s more; each is imported
    where it is used."""
    heavy = ("sklearn", "scipy.stats", "scipy.special", "scipy.optimize", "scipy.ndimage", "scipy.integrate",
             "scipy.linalg")
    code = (f"import sys, sampling.cli, surrogate; sampling.cli.build_parser(); "
            f"print(sorted(m for m in {heavy!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
