"""The cascade's own rules (surrogate/cascade.py): its screens, their order, their file form."""

import numpy as np
import pytest
import torch

from surrogate.cascade import Cascade, through
from surrogate.ensemble import MLPEnsemble
from surrogate.screen import Interval, Screen


def _screen(steps, threshold=0.5, lo=-3.0, hi=3.0, seed=0):
    return Screen(MLPEnsemble(2, (4,), 1, "silu", seed=seed), threshold, [Interval((0.0, 0.0), lo, hi)], steps=steps)


def test_screens_run_in_the_order_of_their_steps_and_must_be_distinct_and_of_one_threshold():
    c = Cascade([_screen(10), _screen(0), _screen(5)])
    assert c.steps == (0, 5, 10) and c.threshold == 0.5
    with pytest.raises(ValueError, match="distinct steps"):
        Cascade([_screen(0), _screen(0, seed=1)])
    with pytest.raises(ValueError, match="one threshold"):
        Cascade([_screen(0), _screen(5, threshold=0.6)])
    with pytest.raises(ValueError, match="at least one screen"):
        Cascade([])
    with pytest.raises(ValueError, match="integer >= 0"):
        _screen(-1)


def test_its_file_form_comes_back_and_stray_weights_are_refused():
    c = Cascade([_screen(0), _screen(5, seed=1)], record={"answered_band": 0.5})
    back = Cascade.from_parts(c.to_dict(), c.tensors())
    assert back.steps == (0, 5) and back.record == {"answered_band": 0.5}
    x = torch.randn(7, 2)
    for a, b in zip(c.screens, back.screens):
        torch.testing.assert_close(a.scores(x, 4), b.scores(x, 4), rtol=0, atol=0)
    stray = {**c.tensors(), "2.W0": torch.zeros(2, 4)}
    with pytest.raises(ValueError, match="a screen its description does not have"):
        Cascade.from_parts(c.to_dict(), stray)


class _Feed:
    """Inputs of a model without a look ahead: the point itself for the screen and the model."""

    lookahead = None

    def plain(self, t):
        return t.float()

    def model(self, t):
        return t.float() * 10


def test_a_point_leaves_at_the_first_screen_sure_of_it_and_the_rest_reach_the_model():
    scr = _screen(0, lo=-1e9, hi=1e9)  # sure of nothing
    t = torch.as_tensor(np.random.default_rng(0).normal(size=(9, 2)))
    out = through(Cascade([scr]), (scr.intervals[0],), t, _Feed(), 4)
    assert out.rest.all() and np.isnan(out.p).all()
    torch.testing.assert_close(out.inputs, t.float() * 10)
    sure = _screen(0, lo=1e9, hi=1e9)  # every score is below lo: sure unstable everywhere
    out = through(Cascade([sure]), (sure.intervals[0],), t, _Feed(), 4)
    assert not out.rest.any() and np.all(out.p < 0.5) and out.inputs.numel() == 0
