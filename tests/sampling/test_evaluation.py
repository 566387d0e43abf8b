"""The evaluation sets' helpers: the band's unstable partners."""

import numpy as np

from sampling.evaluation import _nearest


def test_nearest_rows_are_those_of_a_brute_force_search():
    """The band's unstable partners: each stable row's nearest unstable row, as every distance shows it."""
    rng = np.random.default_rng(3)
    for dim in (2, 4, 12):
        a, b = rng.uniform(size=(300, dim)), rng.uniform(size=(2000, dim))
        brute = np.argmin(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1), axis=1)
        np.testing.assert_array_equal(_nearest(a, b), brute)
