"""The stacked MLP ensemble: shapes, equivalence with plain members, training, uncertainty."""

import math

import numpy as np
import pytest
import torch

from surrogate.ensemble import (
    MLPEnsemble,
    entropy,
    member_seeds,
    mutual_information,
    train_ensemble,
)


def _x(n=300, dim=3, seed=0):
    return torch.rand(n, dim, generator=torch.Generator().manual_seed(seed)) * 2 - 1


@pytest.mark.parametrize("activation", ["relu", "tanh", "silu"])
def test_batched_path_equals_plain_members(activation):
    ens = MLPEnsemble(3, (16, 8), 4, activation, seed=1)
    x = _x()
    with torch.no_grad():
        plain = torch.stack([torch.sigmoid(ens.member(i)(x)[:, 0]) for i in range(4)])
    torch.testing.assert_close(ens.member_proba(x), plain, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(ens.mean_proba(x), plain.mean(0), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(torch.sigmoid(ens(x)), plain, rtol=1e-5, atol=1e-6)


def test_chunking_does_not_change_results():
    ens = MLPEnsemble(3, (16,), 3, seed=0)
    x = _x(1000)
    torch.testing.assert_close(ens.mean_proba(x, chunk_size=97), ens.mean_proba(x, chunk_size=4096))
    torch.testing.assert_close(ens.member_proba(x, chunk_size=97), ens.member_proba(x, chunk_size=4096))
    assert ens.member_proba(x).shape == (3, 1000) and ens.mean_proba(x).shape == (1000,)


def test_shapes_and_round_trip_through_tensors():
    ens = MLPEnsemble(2, (5, 7), 3, "tanh", seed=4)
    assert len(ens) == 3
    t = ens.tensors()
    assert t["W0"].shape == (3, 2, 5) and t["W1"].shape == (3, 5, 7) and t["W2"].shape == (3, 7, 1)
    assert t["b1"].shape == (3, 1, 7) and t["W0"].dtype == torch.float32
    back = MLPEnsemble.from_tensors(t, "tanh")
    assert back.hidden == (5, 7) and back.n_members == 3 and back.n_in == 2
    x = _x(50, 2)
    assert torch.equal(back.mean_proba(x), ens.mean_proba(x))


def test_initialisation_is_seeded_and_members_differ():
    a, b, c = MLPEnsemble(2, (8,), 3, seed=7), MLPEnsemble(2, (8,), 3, seed=7), MLPEnsemble(2, (8,), 3, seed=8)
    assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters()))
    assert not torch.equal(a.weights[0], c.weights[0])
    assert not torch.equal(a.weights[0][0], a.weights[0][1])
    assert member_seeds(7, 3) == member_seeds(7, 3) != member_seeds(8, 3)


def test_bad_architecture_refused():
    with pytest.raises(ValueError, match="activation"):
        MLPEnsemble(2, (8,), 3, "sigmoid")
    with pytest.raises(ValueError, match="positive"):
        MLPEnsemble(2, (0,), 3)


def test_training_learns_a_half_plane_and_keeps_threads():
    x = _x(800, 2)
    y = (x[:, 0] + 0.5 * x[:, 1] > 0.1).float()
    ens = MLPEnsemble(2, (16, 16), 3, "silu", seed=0)
    threads = torch.get_num_threads()
    h = train_ensemble(ens, x, y, epochs=30, lr=1e-2, batch_size=64, seed=0)
    assert torch.get_num_threads() == threads
    assert h["epochs"] == 30 and len(h["train_loss"]) == 30
    assert h["train_loss"][-1] < 0.5 * h["train_loss"][0]
    xt = _x(2000, 2, seed=5)
    yt = xt[:, 0] + 0.5 * xt[:, 1] > 0.1
    assert ((ens.mean_proba(xt) >= 0.5) == yt).float().mean() > 0.97


def test_training_is_reproducible_and_bootstrap_makes_members_differ():
    x = _x(200, 2)
    y = (x.norm(dim=1) < 0.6).float()
    runs = []
    for _ in range(2):
        ens = MLPEnsemble(2, (8,), 2, seed=0)
        train_ensemble(ens, x, y, epochs=3, seed=3)
        runs.append(ens.tensors())
    assert all(torch.equal(runs[0][k], runs[1][k]) for k in runs[0])
    # identical members trained full-batch stay identical without bootstrap, differ with it
    for bootstrap in (False, True):
        ens = MLPEnsemble(2, (8,), 2, seed=0)
        with torch.no_grad():
            for p in ens.parameters():
                p[1] = p[0]
        train_ensemble(ens, x, y, epochs=3, batch_size=200, bootstrap=bootstrap, seed=0)
        same = torch.equal(ens.weights[0][0], ens.weights[0][1])
        assert same != bootstrap


def test_early_stopping_keeps_best_validation_weights():
    x, xv = _x(200, 2), _x(200, 2, seed=9)
    y = (x[:, 0] > 0).float()
    yv = (xv[:, 0] > 0).float()
    ens = MLPEnsemble(2, (8,), 2, seed=0)
    h = train_ensemble(ens, x, y, x_val=xv, y_val=yv, epochs=40, patience=3, seed=0)
    assert len(h["val_loss"]) == h["epochs"] <= 40
    assert len(h["best_epoch"]) == 2
    with torch.no_grad():
        vl = torch.nn.functional.binary_cross_entropy_with_logits(ens(xv), yv.expand(2, -1), reduction="none").mean(1)
    torch.testing.assert_close(vl, torch.tensor(h["best_val_loss"]), rtol=1e-4, atol=1e-6)


def test_sample_weight_zero_points_are_ignored():
    # the same points with a duplicated, zero-weighted wrong copy train the same classifier
    x = _x(300, 2)
    y = (x[:, 0] > 0).float()
    xx = torch.cat([x, x])
    yy = torch.cat([y, 1 - y])
    w = torch.cat([torch.ones(300), torch.zeros(300)])
    ens = MLPEnsemble(2, (8,), 2, seed=0)
    train_ensemble(ens, xx, yy, sample_weight=w, epochs=20, lr=1e-2, bootstrap=False, seed=0)
    xt = _x(1000, 2, seed=2)
    assert ((ens.mean_proba(xt) >= 0.5) == (xt[:, 0] > 0)).float().mean() > 0.95


def test_mutual_information_and_entropy():
    agree = torch.tensor([[0.9, 0.5, 0.1]] * 4)
    assert torch.allclose(mutual_information(agree), torch.zeros(3, dtype=torch.float64), atol=1e-9)
    h = entropy(agree)
    assert h[1] == pytest.approx(np.log(2)) and h[0] < h[1]
    disagree = torch.tensor([[0.99], [0.01], [0.99], [0.01]])
    assert mutual_information(disagree)[0] > 0.5
    assert (mutual_information(torch.rand(5, 100)) >= 0).all()


# ---------------------------------------------------------------------- several classes
def _three_classes(n, seed):
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(n, 2, generator=g) * 2 - 1
    y = torch.where(x.norm(dim=1) < 0.5, 2, (x[:, 0] > 0).long())
    return x, y


def test_several_outputs_give_class_probabilities_that_sum_to_one():
    ens = MLPEnsemble(2, (8, 8), 3, n_out=4, seed=1)
    x = torch.rand(50, 2)
    assert ens(x).shape == (3, 50, 4)
    mp = ens.member_proba(x, chunk_size=16)  # chunked and whole agree
    assert mp.shape == (3, 50, 4)
    torch.testing.assert_close(mp, ens.member_proba(x))
    torch.testing.assert_close(ens.mean_proba(x, chunk_size=7), mp.mean(0))
    torch.testing.assert_close(mp.sum(-1), torch.ones(3, 50))
    back = MLPEnsemble.from_tensors(ens.tensors(), "relu")
    assert back.n_out == 4
    torch.testing.assert_close(back.mean_proba(x), ens.mean_proba(x))


def test_cross_entropy_training_learns_three_classes():
    x, y = _three_classes(2000, 0)
    xv, yv = _three_classes(500, 1)
    ens = MLPEnsemble(2, (32, 32), 3, "silu", n_out=3, seed=0)
    hist = train_ensemble(ens, x, y, x_val=xv, y_val=yv, epochs=80, seed=0)
    assert hist["val_loss"][-1] < hist["val_loss"][0]
    xt, yt = _three_classes(4000, 2)
    assert (ens.mean_proba(xt).argmax(1) == yt).float().mean() > 0.97


def test_class_indices_outside_the_outputs_are_refused():
    ens = MLPEnsemble(2, (4,), 2, n_out=3)
    with pytest.raises(ValueError, match="class indices must lie in 0..2"):
        train_ensemble(ens, torch.rand(10, 2), torch.full((10,), 3), epochs=1)


def test_class_entropy_and_mutual_information():
    k = 4
    uniform = torch.full((3, 5, k), 1.0 / k)
    torch.testing.assert_close(entropy(uniform), torch.full((5,), math.log(k), dtype=torch.float64))
    assert float(mutual_information(uniform).abs().max()) < 1e-12  # members agree: no disagreement
    sure = torch.eye(k)[:3].unsqueeze(1).expand(3, 5, k)  # three members, each sure of another class
    torch.testing.assert_close(mutual_information(sure), torch.full((5,), math.log(3), dtype=torch.float64))
    # two classes as a column pair equal the binary figures of P(stable)
    p = torch.rand(4, 6)
    pair = torch.stack([1 - p, p], -1)
    torch.testing.assert_close(entropy(pair), entropy(p), atol=1e-6, rtol=0)
    torch.testing.assert_close(mutual_information(pair), mutual_information(p), atol=1e-6, rtol=0)


def test_weights_and_biases_are_views_of_one_parameter():
    """One parameter per ensemble (Adam's step then costs a few operations, not a few per layer); the weights
    and biases are its views, so that what training and ``from_tensors`` write, every layer reads."""
    ens = MLPEnsemble(3, (5, 4), 2, seed=0)
    assert [p is ens.flat for p in ens.parameters()] == [True]
    assert ens.flat.shape == (2, 3 * 5 + 5 + 5 * 4 + 4 + 4 * 1 + 1)
    assert [tuple(W.shape) for W in ens.weights] == [(2, 3, 5), (2, 5, 4), (2, 4, 1)]
    assert [tuple(b.shape) for b in ens.biases] == [(2, 1, 5), (2, 1, 4), (2, 1, 1)]
    with torch.no_grad():
        ens.flat.zero_()
    assert all(float(t.detach().abs().sum()) == 0 for t in [*ens.weights, *ens.biases])
    back = MLPEnsemble.from_tensors(MLPEnsemble(3, (5, 4), 2, seed=1).tensors(), "relu")
    assert torch.equal(back.flat, MLPEnsemble(3, (5, 4), 2, seed=1).flat)
