"""StabilitySurrogate(fourier=K): Fourier features let the networks resolve thin stripes."""

import math

import numpy as np
import pytest
import torch

from surrogate import StabilitySurrogate
from surrogate.domain import n_network_inputs, network_inputs

BOX = dict(lower=[-1.0, -1.0], upper=[1.0, 1.0])


def thin_stripes(z):
    """Seven stripes across the box, each a sixth of its period wide (a striped basin's shape)."""
    z = np.asarray(z)
    return np.cos(7 * math.pi * (z[:, 1] + 0.1 * z[:, 0] ** 2)) > 0.5


def _fit(fourier, z, y, **kw):
    return StabilitySurrogate(**BOX, hidden=(32, 32), n_members=2, epochs=40, fourier=fourier,
                              out_of_domain="ignore", **kw).fit(z, y)


@pytest.fixture(scope="module")
def data():
    z = np.random.default_rng(0).uniform(BOX["lower"], BOX["upper"], (3000, 2))
    zt = np.random.default_rng(1).uniform(BOX["lower"], BOX["upper"], (3000, 2))
    return z, thin_stripes(z), zt, thin_stripes(zt)


def test_fourier_features_resolve_stripes_a_plain_network_smooths_over(data):
    z, y, zt, yt = data
    plain = (_fit(0, z, y).predict(zt) == yt).mean()
    featured = (_fit(4, z, y).predict(zt) == yt).mean()
    assert featured > 0.95 and featured > plain + 0.1, (plain, featured)


def test_the_inputs_are_the_columns_and_their_octaves():
    t = torch.tensor([[0.25, -0.5], [1.0, 0.0]], dtype=torch.float64)
    centre, inv_half = torch.zeros(2, dtype=torch.float64), torch.ones(2, dtype=torch.float64)
    none = torch.zeros(0, dtype=torch.long)
    x = network_inputs(t, centre, inv_half, none, torch.zeros(0, dtype=torch.float64), 3)
    assert x.shape == (2, n_network_inputs(2, 0, 3)) == (2, 14)
    u = t.numpy()
    w = np.stack([2**k * math.pi * u for k in range(3)], 2)  # (point, column, octave)
    # the columns, then the sines of each column's octaves, then their cosines
    np.testing.assert_allclose(x.numpy(), np.hstack([u, np.sin(w).reshape(2, -1), np.cos(w).reshape(2, -1)]),
                               atol=1e-6)
    periodic = network_inputs(t, centre, inv_half, torch.tensor([0]), torch.tensor([math.pi], dtype=torch.float64), 2)
    assert periodic.shape == (2, n_network_inputs(2, 1, 2)) == (2, 15)


def test_save_and_load_keep_the_features(data, tmp_path):
    z, y, zt, _ = data
    m = _fit(3, z[:500], y[:500], periodic={0: 2.0})
    back = StabilitySurrogate.load(m.save(tmp_path / "m.pt"), out_of_domain="ignore")
    assert back.fourier == 3
    np.testing.assert_array_equal(back.stable_proba(zt[:100]), m.stable_proba(zt[:100]))
    assert "Fourier features, 3 octaves" in back.metadata_["architecture"]["input_scaling"]


@pytest.mark.parametrize("bad", [-1, 2.5, True, "4", 17])
def test_a_bad_number_of_octaves_is_refused(bad, data):
    with pytest.raises(ValueError, match=r"fourier must be a whole number of octaves in 0\.\.16, got"):
        _fit(bad, data[0][:100], data[1][:100])


def test_the_octaves_are_those_of_the_fit_not_a_later_parameter(data, tmp_path):
    """set_params(fourier=...) after a fit changes nothing until the next cold fit; the file keeps
    the fitted octaves, and a file whose octaves do not match its networks is refused."""
    import torch as _t

    m = _fit(2, data[0][:300], data[1][:300])
    p = m.stable_proba(data[2][:50])
    m.set_params(fourier=np.int64(3))
    np.testing.assert_array_equal(m.stable_proba(data[2][:50]), p)
    path = m.save(tmp_path / "m.pt")
    assert StabilitySurrogate.load(path, out_of_domain="ignore").fourier == 2
    blob = _t.load(path, weights_only=True)
    import json

    from surrogate.model_file import checksum

    meta = json.loads(blob["metadata"])
    meta["params"]["fourier"] = 1
    blob["metadata"] = json.dumps(meta)
    blob["checksum"] = checksum(blob["tensors"], blob["metadata"], blob["history"])
    _t.save(blob, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="the networks take 10 inputs, but the domain, periodic coordinates and "
                                         r"Fourier octaves \(1\) make 6"):
        StabilitySurrogate.load(tmp_path / "bad.pt")


def test_a_warm_fit_with_other_features_is_refused(data):
    m = _fit(2, data[0][:300], data[1][:300])
    m.set_params(fourier=3)
    with pytest.raises(ValueError, match=r"warm_start needs the fitted architecture \(inputs, hidden"):
        m.fit(data[0][:300], data[1][:300], warm_start=True)
