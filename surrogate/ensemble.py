"""A deep ensemble of small MLPs, stored as stacked weights, and its training.

All members share one architecture, so their weights are stacked into tensors of shape
``(members, in, out)`` and every layer of every member is one ``torch.baddbmm``.  Training
updates all members at once (the loss is the sum of the members' losses, so their gradients
and Adam's element-wise updates stay independent); inference runs in float32 under
``torch.inference_mode()`` in chunks that bound memory.

Inputs here are already scaled to ``[-1, 1]`` (see :mod:`surrogate.estimator`).  With one output
(``n_out = 1``, the stability classifier) the outputs are logits of P(stable) and the loss is binary
cross-entropy; with ``n_out = K >= 2`` (one class per attractor, :mod:`surrogate.basin_model`) they
are the K logits of a softmax and the loss is cross-entropy.

How the members differ
----------------------
* **Initialisation**: member ``m`` draws its initial weights from its own generator, seeded with
  the ``m``-th child of ``numpy.random.SeedSequence(seed)``.
* **Bootstrap**: with ``bootstrap=True`` member ``m`` trains on ``n`` points drawn with
  replacement from the ``n`` training points (about 63 % distinct), so the members disagree where
  the data are thin -- which is what :func:`mutual_information` measures.
* **Order**: each member sees its mini-batches in its own order.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F

__all__ = [
    "MLPEnsemble",
    "train_ensemble",
    "member_seeds",
    "entropy",
    "mutual_information",
    "ACTIVATIONS",
]

#: Activations by name: ``(in-place function, out-of-place module class)``.
ACTIVATIONS = {
    "relu": (torch.relu_, torch.nn.ReLU),
    "tanh": (torch.tanh_, torch.nn.Tanh),
    "silu": (lambda h: F.silu(h, inplace=True), torch.nn.SiLU),
}

#: Points per chunk of the inference path: about ``members * chunk * width * 4`` bytes live.
DEFAULT_CHUNK = 16384


def member_seeds(seed: int, n_members: int) -> list[int]:
    """Per-member initialisation seeds derived from one seed (``SeedSequence.spawn``)."""
    children = np.random.SeedSequence(int(seed)).spawn(n_members)
    return [int(c.generate_state(1, dtype=np.uint64)[0]) >> 1 for c in children]


class MLPEnsemble(torch.nn.Module):
    """``n_members`` MLPs of identical shape with their weights stacked along a first axis.

    Parameters
    ----------
    n_in : int
        Number of inputs (the system dimension).
    hidden : sequence of int
        Widths of the hidden layers.
    n_members : int
        Number of ensemble members.
    activation : {"relu", "tanh", "silu"}
        Hidden-layer activation.
    seed : int
        Seed of the initial weights (see the module docstring); ignored if ``init=False``.
    init : bool
        Draw initial weights (``False`` leaves zeros, for :meth:`from_tensors`).
    n_out : int
        Outputs per member: 1, the logit of P(stable); ``K >= 2``, the logits of K classes.

    Attributes
    ----------
    flat : torch.nn.Parameter, shape (n_members, n_weights), float32
        Every weight and bias of each member in one row (layer by layer, each weight matrix then
        its bias): the ensemble's one parameter, so that Adam updates one tensor a step rather than
        two a layer, the same arithmetic element for element.
    weights : list of torch.Tensor
        Views of ``flat``: ``weights[l]`` has shape ``(n_members, in_l, out_l)``, float32.
    biases : list of torch.Tensor
        Views of ``flat``: ``biases[l]`` has shape ``(n_members, 1, out_l)``, float32.
    """

    def __init__(
        self,
        n_in: int,
        hidden: Sequence[int],
        n_members: int,
        activation: str = "relu",
        *,
        seed: int = 0,
        init: bool = True,
        n_out: int = 1,
    ) -> None:
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
        hidden = tuple(int(h) for h in hidden)
        if int(n_in) < 1 or int(n_members) < 1 or int(n_out) < 1 or any(h < 1 for h in hidden):
            raise ValueError(
                f"n_in, n_members, n_out and hidden widths must be positive, got n_in={n_in}, "
                f"n_members={n_members}, n_out={n_out}, hidden={hidden}"
            )
        self.n_in, self.hidden, self.n_members = int(n_in), hidden, int(n_members)
        self.n_out = int(n_out)
        self.activation = activation
        sizes = (self.n_in, *hidden, self.n_out)
        self._layout, at = [], 0  # per layer: (where its weights start in a row of flat, in, out)
        for a, b in zip(sizes[:-1], sizes[1:]):
            self._layout.append((at, a, b))
            at += a * b + b
        self.flat = torch.nn.Parameter(torch.zeros(self.n_members, at))
        self._act = ACTIVATIONS[activation][0]
        self._frozen: tuple | None = None
        if init:
            self.reset(seed)

    # ------------------------------------------------------------------ weights
    @property
    def weights(self) -> list[torch.Tensor]:
        """``weights[l]``, shape ``(n_members, in_l, out_l)``: views of :attr:`flat`."""
        return [self.flat[:, o:o + a * b].unflatten(1, (a, b)) for o, a, b in self._layout]

    @property
    def biases(self) -> list[torch.Tensor]:
        """``biases[l]``, shape ``(n_members, 1, out_l)``: views of :attr:`flat`."""
        return [self.flat[:, o + a * b:o + a * b + b].unsqueeze(1) for o, a, b in self._layout]

    @torch.no_grad()
    def reset(self, seed: int) -> None:
        """Draw fresh initial weights, member ``m`` from its own seeded generator.

        Weights are uniform in ``±sqrt(6 / fan_in)`` (He) for ReLU/SiLU and
        ``±sqrt(6 / (fan_in + fan_out))`` (Glorot) for tanh; biases uniform in
        ``±1 / sqrt(fan_in)``, except the first layer's, uniform in ``±1`` so that the first
        layer's hyperplanes cut the scaled domain ``[-1, 1]^n`` everywhere.
        """
        for m, s in enumerate(member_seeds(seed, self.n_members)):
            g = torch.Generator().manual_seed(s)
            for layer, (W, b) in enumerate(zip(self.weights, self.biases)):
                fan_in, fan_out = W.shape[1], W.shape[2]
                if self.activation == "tanh":
                    k = math.sqrt(6.0 / (fan_in + fan_out))
                else:
                    k = math.sqrt(6.0 / fan_in)
                W[m].uniform_(-k, k, generator=g)
                kb = 1.0 if layer == 0 else 1.0 / math.sqrt(fan_in)
                b[m].uniform_(-kb, kb, generator=g)
        self._frozen = None

    def tensors(self) -> dict[str, torch.Tensor]:
        """The weights as plain tensors ``{"W0": ..., "b0": ..., ...}`` (copies, float32)."""
        out = {}
        for i, (W, b) in enumerate(zip(self.weights, self.biases)):
            out[f"W{i}"] = W.detach().clone()
            out[f"b{i}"] = b.detach().clone()
        return out

    @classmethod
    def from_tensors(cls, tensors: dict[str, torch.Tensor], activation: str) -> "MLPEnsemble":
        """Rebuild an ensemble from :meth:`tensors` output; the shapes give the architecture."""
        n_layers = sum(1 for k in tensors if k.startswith("W"))
        Ws = [tensors[f"W{i}"] for i in range(n_layers)]
        bs = [tensors[f"b{i}"] for i in range(n_layers)]
        if n_layers < 1 or any(W.ndim != 3 for W in Ws):
            raise ValueError("weight tensors do not describe an ensemble")
        ens = cls(Ws[0].shape[1], [W.shape[2] for W in Ws[:-1]], Ws[0].shape[0], activation, init=False,
                  n_out=Ws[-1].shape[2])
        with torch.no_grad():
            for P, T in zip([*ens.weights, *ens.biases], [*Ws, *bs]):
                if P.shape != T.shape:
                    raise ValueError(f"weight tensor of shape {tuple(T.shape)} where {tuple(P.shape)} fits")
                P.copy_(T.to(torch.float32))
        return ens

    def member(self, i: int) -> torch.nn.Sequential:
        """Member ``i`` as an ordinary ``torch.nn.Sequential`` of ``Linear`` layers (a copy)."""
        act_cls = ACTIVATIONS[self.activation][1]
        layers: list[torch.nn.Module] = []
        for layer, (W, b) in enumerate(zip(self.weights, self.biases)):
            lin = torch.nn.Linear(W.shape[1], W.shape[2])
            with torch.no_grad():
                lin.weight.copy_(W[i].T)
                lin.bias.copy_(b[i, 0])
            layers.append(lin)
            if layer < len(self._layout) - 1:
                layers.append(act_cls())
        return torch.nn.Sequential(*layers)

    def __len__(self) -> int:
        return self.n_members

    # ------------------------------------------------------------------ evaluation
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits ``(n_members, batch)`` (``(n_members, batch, n_out)`` with several outputs) for ``x`` of
        shape ``(batch, n_in)`` (shared by all members) or ``(n_members, batch, n_in)`` (one batch per
        member, as in training)."""
        if x.ndim == 2:
            x = x.expand(self.n_members, *x.shape)
        h = x
        last = len(self._layout) - 1  # the layer count, without building every weight's view for it
        for i, (W, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(b, h, W)
            if i < last:
                h = _act_out(self.activation, h)
        return h.squeeze(-1) if self.n_out == 1 else h

    def _layers(self) -> tuple:
        if self._frozen is None:
            self._frozen = tuple((W.detach(), b.detach()) for W, b in zip(self.weights, self.biases))
        return self._frozen

    def _chunk_logits(self, x: torch.Tensor) -> torch.Tensor:
        """Logits ``(n_members, batch[, n_out])`` of one float32 chunk, in place, no autograd."""
        layers = self._layers()
        act = self._act
        W, b = layers[0]
        h = torch.baddbmm(b, x.expand(self.n_members, x.shape[0], x.shape[1]), W)
        for W, b in layers[1:]:
            act(h)
            h = torch.baddbmm(b, h, W)
        return h.squeeze(-1) if self.n_out == 1 else h

    def _chunk_proba(self, x: torch.Tensor) -> torch.Tensor:
        """Members' probabilities of one chunk: the sigmoid of one logit, the softmax of several."""
        h = self._chunk_logits(x)
        return torch.sigmoid_(h) if self.n_out == 1 else torch.softmax(h, -1)

    def _classes(self) -> tuple:
        return () if self.n_out == 1 else (self.n_out,)

    def mean_proba(self, x: torch.Tensor, chunk_size: int = DEFAULT_CHUNK) -> torch.Tensor:
        """Ensemble-mean probability float32 for scaled float32 ``x (batch, n_in)``: ``(batch,)``, or
        ``(batch, n_out)`` with several outputs (each row sums to 1)."""
        n = x.shape[0]
        with torch.inference_mode():
            if n <= chunk_size:
                return self._chunk_proba(x).mean(0)
            out = torch.empty(n, *self._classes(), dtype=torch.float32)
            for s in range(0, n, chunk_size):
                torch.mean(self._chunk_proba(x[s : s + chunk_size]), 0, out=out[s : s + chunk_size])
            return out

    def member_proba(self, x: torch.Tensor, chunk_size: int = DEFAULT_CHUNK) -> torch.Tensor:
        """Per-member probabilities float32 for scaled float32 ``x``: ``(n_members, batch)``, or
        ``(n_members, batch, n_out)`` with several outputs."""
        n = x.shape[0]
        with torch.inference_mode():
            if n <= chunk_size:
                return self._chunk_proba(x)
            out = torch.empty(self.n_members, n, *self._classes(), dtype=torch.float32)
            for s in range(0, n, chunk_size):
                out[:, s : s + chunk_size] = self._chunk_proba(x[s : s + chunk_size])
            return out


def _act_out(name: str, h: torch.Tensor) -> torch.Tensor:
    if name == "relu":
        return torch.relu(h)
    if name == "tanh":
        return torch.tanh(h)
    return F.silu(h)


# ---------------------------------------------------------------------- uncertainty
def _entropy(p: torch.Tensor, classes: bool) -> torch.Tensor:
    """Entropy [nat] of P(stable) ``p``, or of class probabilities along the last axis (``classes``)."""
    if classes:
        return -torch.special.xlogy(p, p).sum(-1)
    p = p.clamp(1e-7, 1 - 1e-7)
    return -(p * torch.log(p) + (1 - p) * torch.log1p(-p))


def entropy(member_p: torch.Tensor) -> torch.Tensor:
    """Predictive (total) entropy ``H(mean_m p_m)`` [nat] of ``member_p``: ``(members, batch)`` P(stable), or
    ``(members, batch, classes)`` class probabilities; shape ``(batch,)``."""
    return _entropy(member_p.double().mean(0), member_p.ndim == 3)


def mutual_information(member_p: torch.Tensor) -> torch.Tensor:
    """Epistemic uncertainty ``H(mean_m p_m) - mean_m H(p_m)`` [nat] (BALD), ``>= 0``, of ``member_p`` as
    :func:`entropy` takes it.

    Zero when all members agree, whatever their confidence; largest where confident members
    disagree -- where a new label teaches the ensemble most.
    """
    p, classes = member_p.double(), member_p.ndim == 3
    return (_entropy(p.mean(0), classes) - _entropy(p, classes).mean(0)).clamp_min(0.0)


# ---------------------------------------------------------------------- training
def _loss_per_member(logits: torch.Tensor, y: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """Weighted mean loss per member; ``y, w`` of shape ``(members, batch)``: BCE of ``logits (members, batch)``
    with float labels, or cross-entropy of ``logits (members, batch, classes)`` with class indices."""
    if logits.ndim == 3:
        ce = F.cross_entropy(logits.flatten(0, 1), y.flatten(), reduction="none").view_as(w)
        return (ce * w).mean(1)
    return (F.binary_cross_entropy_with_logits(logits, y, reduction="none") * w).mean(1)


def train_ensemble(
    ensemble: MLPEnsemble,
    x: torch.Tensor,
    y: torch.Tensor,
    *,
    sample_weight: torch.Tensor | None = None,
    x_val: torch.Tensor | None = None,
    y_val: torch.Tensor | None = None,
    epochs: int = 60,
    lr: float = 1e-2,
    weight_decay: float = 0.0,
    batch_size: int = 128,
    bootstrap: bool = True,
    patience: int = 20,
    min_lr_ratio: float = 0.02,
    seed: int = 0,
    threads: int | None = 1,
) -> dict:
    """Train all members at once with Adam on BCE-with-logits (cross-entropy with several outputs); return
    the history.

    Parameters
    ----------
    ensemble : MLPEnsemble
        Trained in place, starting from its current weights (so calling this again on a
        trained ensemble is a warm start).
    x : torch.Tensor, shape (n, n_in), float32
        Scaled training inputs.
    y : torch.Tensor, shape (n,)
        Labels: float32, 1 = stable, 0 = unstable; with several outputs, int64 class indices in
        ``0 .. n_out - 1``.
    sample_weight : torch.Tensor, shape (n,), optional
        Non-negative weights of the training points (normalised to mean 1).
    x_val, y_val : torch.Tensor, optional
        Validation data.  If given, each member keeps the weights of its epoch with the lowest
        validation loss, and training stops when no member has improved for ``patience`` epochs.
    epochs : int
        Maximum number of passes over each member's (bootstrap) training set.
    lr : float
        Initial Adam step size; it decays along a cosine to ``lr * min_lr_ratio`` at ``epochs``.
    weight_decay : float
        L2 penalty coefficient passed to Adam.
    batch_size : int
        Points per member per step.
    bootstrap : bool
        Train each member on its own bootstrap resample (see the module docstring).
    patience : int
        Epochs without validation improvement before stopping (only with validation data).
    min_lr_ratio : float
        Final step size over initial step size of the cosine schedule.
    seed : int
        Seed of the bootstrap draws and the mini-batch order (one ``torch.Generator``).
    threads : int or None
        torch intra-op threads while training, restored afterwards (``None``: leave torch's
        setting).  Mini-batches this small run as fast on one thread as on several, and
        multi-threaded small operations slow down by an order of magnitude when other processes
        share the cores.

    Returns
    -------
    dict
        ``train_loss`` and (with validation data) ``val_loss``: per-epoch ensemble-averaged
        BCE or cross-entropy [nat]; ``epochs`` run; ``best_epoch`` (per member, with validation data);
        ``seconds`` of training.
    """
    y = _as_targets(ensemble, y, "y")
    if y_val is not None:
        y_val = _as_targets(ensemble, y_val, "y_val")
    previous = torch.get_num_threads()
    if threads is not None and threads != previous:
        torch.set_num_threads(int(threads))
    try:
        return _train(
            ensemble, x, y, sample_weight, x_val, y_val, int(epochs), float(lr), float(weight_decay),
            int(batch_size), bool(bootstrap), int(patience), float(min_lr_ratio), int(seed),
        )
    finally:
        if torch.get_num_threads() != previous:
            torch.set_num_threads(previous)


def _as_targets(ensemble: MLPEnsemble, y: torch.Tensor, name: str) -> torch.Tensor:
    """``y`` as the loss takes it: float32 P(stable) labels, or int64 class indices of the ensemble's outputs."""
    if ensemble.n_out == 1:
        return y.to(torch.float32)
    y = y.to(torch.int64)
    if y.numel() and not bool(((y >= 0) & (y < ensemble.n_out)).all()):
        raise ValueError(f"{name}: class indices must lie in 0..{ensemble.n_out - 1}")
    return y


def _train(ensemble, x, y, sample_weight, x_val, y_val, epochs, lr, weight_decay, batch_size,
           bootstrap, patience, min_lr_ratio, seed) -> dict:
    t0 = time.perf_counter()
    M, n = ensemble.n_members, x.shape[0]
    g = torch.Generator().manual_seed(int(seed) + 0x5EED)
    if sample_weight is None:
        w = torch.ones(n, dtype=torch.float32)
    else:
        w = sample_weight.to(torch.float32)
        w = w / w.mean()
    if bootstrap:
        idx = torch.randint(n, (M, n), generator=g)
    else:
        idx = torch.arange(n).expand(M, n)
    have_val = x_val is not None and y_val is not None and len(y_val) > 0
    params = list(ensemble.parameters())
    opt = torch.optim.Adam(params, lr=lr, weight_decay=weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(int(epochs), 1), eta_min=lr * min_lr_ratio)
    bs = max(1, min(int(batch_size), n))
    history: dict = {"train_loss": [], "seconds": 0.0, "epochs": 0}
    if have_val:
        history["val_loss"] = []
        best = torch.full((M,), math.inf)
        best_epoch = torch.full((M,), -1, dtype=torch.long)
        best_params = [p.detach().clone() for p in params]
        y_val_m = (y_val.to(torch.int64) if ensemble.n_out > 1 else y_val.to(torch.float32)).expand(M, -1)
        w_val = torch.ones_like(y_val_m)
    ensemble.train()
    for epoch in range(int(epochs)):
        order = torch.gather(idx, 1, torch.argsort(torch.rand(M, n, generator=g), dim=1))
        total = torch.zeros(())
        for s in range(0, n, bs):
            b = order[:, s : s + bs]
            rows = b.reshape(-1)  # index_select, not x[b]: the same rows, a third of the gather's time
            loss_m = _loss_per_member(ensemble(x.index_select(0, rows).view(*b.shape, -1)),
                                      y.index_select(0, rows).view(b.shape), w.index_select(0, rows).view(b.shape))
            loss = loss_m.sum()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += loss.detach() * b.shape[1]
        sched.step()
        history["train_loss"].append(float(total) / (n * M))
        history["epochs"] = epoch + 1
        if have_val:
            with torch.no_grad():
                vl = _loss_per_member(ensemble(x_val), y_val_m, w_val)
            history["val_loss"].append(float(vl.mean()))
            better = vl < best
            if bool(better.any()):
                best = torch.where(better, vl, best)
                best_epoch[better] = epoch
                with torch.no_grad():
                    for bp, p in zip(best_params, params):
                        bp[better] = p[better]
            if bool((epoch - best_epoch >= patience).all()):
                break
    if have_val:
        with torch.no_grad():
            for bp, p in zip(best_params, params):
                p.copy_(bp)
        history["best_epoch"] = best_epoch.tolist()
        history["best_val_loss"] = best.tolist()
    ensemble.eval()
    ensemble._frozen = None
    history["seconds"] = time.perf_counter() - t0
    return history
