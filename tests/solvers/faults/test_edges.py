"""Batched bracketing: many sequences refined in the same passes, each as it would be alone."""

import numpy as np

from solvers.faults.edges import refine_edges, refine_edges_many


def test_many_sequences_refine_as_alone():
    def ev(edge):
        return lambda t: np.asarray(t) <= edge

    edges = (0.1234, 0.5, 0.77777)
    grid = np.linspace(0.0, 1.0, 11)
    calls = []

    def evaluate(news):
        calls.append([len(n) for n in news])
        return [ev(e)(n) for e, n in zip(edges, news)]

    got, passes = refine_edges_many(evaluate, [grid] * 3, [ev(e)(grid) for e in edges], 1e-4, 9)
    for e, (t, y, n) in zip(edges, got):
        t1, y1, n1, p1 = refine_edges(ev(e), grid, ev(e)(grid), 1e-4, 9)
        np.testing.assert_array_equal(t, t1)
        np.testing.assert_array_equal(y, y1)
        assert n == n1 and p1 <= passes
    assert len(calls) == passes
    assert calls[0] == [9, 9, 9]
