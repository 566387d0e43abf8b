"""The active-learning loop: label where the surrogate is unsure, retrain, repeat.

Round 0 labels an initial design: reverse-time runs from the initial region (their in-domain
samples are stable by construction, with their time-to-region) and a small uniform set labelled
by forward simulation; a validation set (uniform points and a band around the boundary) is
labelled once.  Each later round builds a candidate pool (scrambled Sobol over the domain plus
jittered points near the current decision boundary), scores it by the ensemble's uncertainty,
picks a batch that is both uncertain and spread out, labels it with the solver, adds adaptive
reverse-time runs where the boundary is covered thinly, and retrains with a warm start.  Every
finished round is checkpointed; a run started again on the same ``workdir`` resumes after the
last finished round.

Labels used counts every trajectory simulated for training: one per forward label and one
per reverse-time run.  Validation labels are counted separately.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from solvers import ODESystem, lyapunov_ellipsoid, reverse_time_tlroa
from solvers.ode.checks import positive_int, positive_number
from solvers.region.labels import DEFAULT_HORIZON, KINDS, ROA_HORIZON, along_times, label_horizon
from surrogate import StabilitySurrogate

from .acquisition import acquisition_scores, select_diverse
from .checkpoint import RoundStore
from .evaluation import band_test_set, evaluate, farthest_per_run, reverse_time_ends, uniform_test_set
from .oracle import Oracle, progress_bar
from .pools import near_boundary, sobol_points, uniform_points
from .seeding import SurfaceSeeds
from .state import History, LearnerState

__all__ = ["ActiveLearner", "History", "LearnerState"]

#: What a checkpoint written before a setting was recorded did (no along labels, no reverse pool).
_UNRECORDED = {"along": [], "reverse_pool": 0}


class ActiveLearner:
    """Active learning of a system's stability region.

    Parameters
    ----------
    system : ODESystem
        The oracle's system (plant or user system).
    surrogate : StabilitySurrogate, optional
        An unfitted model with the hyperparameters to use (default: ``StabilitySurrogate(system)``).
    horizon : float
        TLRoA horizon T [s]: the ``tlroa`` labels' horizon and, for both kinds, the reverse runs'.
    kind : {"tlroa", "roa"}
        Which label to learn.
    roa_horizon : float, optional
        For ``kind="roa"``: the labels settle within it [s] (default
        :data:`solvers.region.labels.ROA_HORIZON`, 10 s); refused with ``kind="tlroa"``.
    seed : int
        The only source of randomness of the loop (rounds draw from ``(seed, round)``).
    workdir : path, optional
        Checkpoint directory; a run on a directory holding a checkpoint resumes from it.
    ellipsoid : solvers.Ellipsoid, optional
        Initial region (default ``lyapunov_ellipsoid(system)``).
    n_val, n_val_band : int
        Uniform and band validation points (labelled once, not counted in the budget).
    band_crossings : int, optional
        Distinct crossings the validation band spreads around, its stable ends from uniform draws
        and from as many fresh reverse-time runs (:func:`sampling.evaluation.reverse_time_ends`),
        so that the threshold and margin chosen on it see the whole boundary (``roa train``:
        :data:`sampling.evaluation.BAND_CROSSINGS`).  Default: ``n_val_band // 4`` from uniform
        draws alone.
    reverse_pool : int
        Stable states from this many fresh reverse-time runs per round join the acquisition pool
        (:func:`sampling.evaluation.reverse_time_ends`), with their jittered copies where the model
        is unsure: where the stable set is a small share of the box, a uniform pool holds few
        points near most of its boundary (``roa train``: at every dimension).  Default 0: none.
    pool_size : int
        Sobol candidates per round.
    initial_fraction : float
        Share of the budget spent on the round-0 uniform design [-].
    reverse_fraction : float
        Share of the budget spent on reverse-time runs (round 0 and adaptive seeding) [-].
    seed_every : int
        Adaptive reverse-time seeding every this many rounds, with that many rounds' share of
        runs: a batch of backward runs costs about as much as a single run (the tight
        tolerance makes it overhead-bound), so fewer, larger batches save most of the time.
    acquisition : {"entropy", "mutual_information", "std"}
    patience : int >= 0 or None
        Rounds without improvement of the band validation accuracy before stopping; None: the
        label budget alone ends the run.
    min_improvement : float
        Smallest accuracy gain that counts as improvement [-].
    baseline : bool
        Also train a surrogate on uniform random points at the same label counts.
    baseline_every : int
        Evaluate the baseline every this many rounds (and at the last round).
    final_epochs : int, optional
        After the last round, continue training the model (warm start) for this many epochs on
        all the data; rounds use the template's ``epochs``.
    round_epochs : int, optional
        Epochs of the warm-started fits of rounds 1, 2, ... (default the template's ``epochs``,
        which round 0's cold fit always uses): a warm start only has to absorb one round's new
        labels, so it needs far fewer epochs than a fit from scratch.
    replay : float, optional
        The warm fits of rounds 1, 2, ... train on the round's new points and at most ``replay``
        times as many earlier ones drawn at random (from ``(seed, round)``), not on all points;
        the last fit (``final_epochs``) and round 0 use all.  Default None: all points.
    progress : bool
        Show progress bars (labelling, training).
    label_options : dict, optional
        Extra keyword arguments for :func:`solvers.label` (tolerances, method).
    reverse_options : dict, optional
        Integrator settings of the reverse-time runs (``method``, ``rtol``, ``atol`` of
        :func:`solvers.reverse_time_tlroa`; default its tight 1e-10).  Their samples are stored
        as stable without a forward check, so a looser tolerance trades label noise next to
        the boundary for time: at dimension 8 and above the tight runs dominate labelling.
    executor : object, optional
        Where labelling batches run (``solvers.label_details``'s ``executor``;
        :func:`sampling.executors.open_executor` builds one).  The labels do not depend on it.
    store : sampling.store.LabelStore, optional
        The labelled-data store: every labelled batch is appended as it finishes, and a point
        the store already holds (a run killed mid-round and started again) is read back, not
        simulated again.
    along : sequence of float, optional
        Times after the start [s] at which the states that the runs of the uniform design and of
        the acquired batches pass are labelled too, exactly and at no extra simulation
        (:func:`solvers.label_details`'s ``along``); those inside the domain join the training
        data as source ``"along"`` (stored too) and count nothing against the budget, which
        counts simulations.  Runs from points near the boundary stay near it for a while, so
        short times give labels where they are scarce.  Default: none.  Needs a system with one
        stage.
    """

    def __init__(
        self,
        system: ODESystem,
        surrogate: StabilitySurrogate | None = None,
        horizon: float = DEFAULT_HORIZON,
        kind: str = "tlroa",
        roa_horizon: float | None = None,
        seed: int = 0,
        workdir=None,
        *,
        ellipsoid=None,
        n_val: int = 2000,
        n_val_band: int = 1000,
        pool_size: int = 20000,
        initial_fraction: float = 0.05,
        reverse_fraction: float = 0.0125,
        seed_every: int = 4,
        acquisition: str = "entropy",
        patience: int = 3,
        min_improvement: float = 1e-3,
        baseline: bool = False,
        baseline_every: int = 2,
        final_epochs: int | None = None,
        round_epochs: int | None = None,
        progress: bool = False,
        label_options: dict | None = None,
        reverse_options: dict | None = None,
        executor=None,
        store=None,
        along=None,
        replay: float | None = None,
        band_crossings: int | None = None,
        reverse_pool: int = 0,
    ) -> None:
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
        horizon = positive_number("horizon [s]", horizon)
        for nm, v in (("initial_fraction", initial_fraction), ("reverse_fraction", reverse_fraction)):
            if not 0 <= v < 1:
                raise ValueError(f"{nm} must lie in [0, 1), got {v}")
        if acquisition not in ("entropy", "mutual_information", "std"):
            raise ValueError(f"acquisition must be entropy, mutual_information or std, got {acquisition!r}")
        self.system = system
        self.template = surrogate if surrogate is not None else StabilitySurrogate(system)
        self.horizon = float(horizon)
        self.kind = kind
        self.seed = int(seed)
        self.workdir = None if workdir is None else Path(workdir)
        self.ellipsoid = ellipsoid if ellipsoid is not None else lyapunov_ellipsoid(system)
        self.n_val, self.n_val_band = int(n_val), int(n_val_band)
        self.pool_size = int(pool_size)
        self.initial_fraction = float(initial_fraction)
        self.reverse_fraction = float(reverse_fraction)
        self.seed_every = positive_int("seed_every", seed_every)
        self.acquisition = acquisition
        if patience is not None and (isinstance(patience, (bool, np.bool_)) or not isinstance(
                patience, (int, np.integer)) or patience < 0):
            raise ValueError(f"patience must be an integer >= 0 or None, got {patience!r}")
        self.patience = None if patience is None else int(patience)
        self.min_improvement = float(min_improvement)
        self.baseline = bool(baseline)
        self.baseline_every = positive_int("baseline_every", baseline_every)
        self.final_epochs = None if final_epochs is None else positive_int("final_epochs", final_epochs)
        self.round_epochs = None if round_epochs is None else positive_int("round_epochs", round_epochs)
        self.progress = bool(progress)
        self.label_options = dict(label_options or {})
        if "roa_horizon" in self.label_options:  # the older spelling, through label_options
            old = self.label_options.pop("roa_horizon")
            if roa_horizon is not None and float(old) != float(roa_horizon):
                raise ValueError(f"roa_horizon ({roa_horizon!r}) and label_options['roa_horizon'] ({old!r}) disagree")
            roa_horizon = old
        if roa_horizon is not None and kind != "roa":
            raise ValueError(f"roa_horizon ({roa_horizon!r}) is the label horizon of kind 'roa'; kind {kind!r} "
                             "labels within horizon")
        self.roa_horizon = positive_number("roa_horizon [s]", ROA_HORIZON if roa_horizon is None else roa_horizon)
        self.reverse_options = dict(reverse_options or {})
        unknown = sorted(set(self.reverse_options) - {"method", "rtol", "atol"})
        if unknown:
            raise ValueError(f"reverse_options takes method, rtol and atol, got {', '.join(map(repr, unknown))}")
        self.executor, self.store = executor, store
        self.along = along_times(system, along)
        self.replay = None if replay is None else positive_number("replay", replay)
        self.band_crossings = None if band_crossings is None else positive_int("band_crossings", band_crossings)
        self.reverse_pool = 0 if not reverse_pool else positive_int("reverse_pool", reverse_pool)
        if store is not None:  # the stored rows must answer this learner's question
            store.require_settings(modulo_period=bool(self.label_options.get("modulo_period", False)))
        self.oracle = Oracle(system, kind, self.label_horizon, self.ellipsoid, executor=executor, store=store,
                             along=self.along, label_options=self.label_options, progress=self.progress)
        self.lower, self.upper = system.lower, system.upper
        self.scale = self.upper - self.lower

    # ------------------------------------------------------------------ oracle
    @property
    def label_horizon(self) -> float:
        """The horizon the forward labels answer [s]: T for ``tlroa``, the ``roa`` horizon for ``roa``."""
        return label_horizon(self.kind, self.horizon, self.roa_horizon)

    def label_fn(self, z):
        """``z -> bool labels`` with this learner's settings (for test sets and bisection; no bar)."""
        return self.oracle(np.asarray(z, dtype=np.float64), show=False, source="validation")[0]

    def labeller_for(self, source: str):
        """Like :meth:`label_fn`, the points stored (with a store) as made by ``source``."""
        return lambda z: self.oracle(np.asarray(z, dtype=np.float64), show=False, source=source)[0]

    def _reverse(self, s_dirs: np.ndarray, n_samples: int = 10):
        """Reverse-time runs from sphere directions.

        Returns the in-domain samples (stable by construction), the end points (NaN where a run
        has none) and, per run, its in-domain sample of largest reverse time (NaN if none): the
        point where the run last crosses the domain, where the classifier's uncertainty is read.
        """
        z_ini = self.ellipsoid.from_sphere(s_dirs)
        res = reverse_time_tlroa(self.system, self.horizon, initial=z_ini, ellipsoid=self.ellipsoid,
                                 n_samples=n_samples, seed=self.seed, executor=self.executor, **self.reverse_options)
        pts = res.interior
        inside = self.system.in_domain(torch.as_tensor(pts)).numpy() if len(pts) else np.zeros(0, bool)
        if self.store is not None and inside.any():
            new = ~self.store.lookup(pts[inside], kind=self.kind, horizon=self.horizon)[0]
            self.store.append(pts[inside][new], np.ones(int(new.sum()), bool), kind=self.kind, horizon=self.horizon,
                              source="reverse", round=self.oracle.round, time_to_region=res.interior_time[inside][new])
        dim = self.system.dim
        end = np.full((len(s_dirs), dim), np.nan)
        end[res.boundary_index] = res.boundary
        rep = np.full((len(s_dirs), dim), np.nan)
        runs, far = farthest_per_run(pts[inside], res.interior_index[inside], res.interior_time[inside])
        rep[runs] = far
        return pts[inside], end, rep

    def _seed_uncertainty(self, model, rep: np.ndarray) -> np.ndarray:
        """The model's uncertainty at each run's representative point (0 where it has none)."""
        unc = np.zeros(len(rep))
        ok = np.isfinite(rep).all(axis=1)
        if ok.any():
            unc[ok] = model.uncertainty(rep[ok], kind=self.acquisition, out_of_domain="ignore")
        return unc

    # ------------------------------------------------------------------ model
    def _model_params(self) -> dict:
        """The template's hyperparameters; with labels modulo the period, the system's periodic
        coordinates as the model's (unless the template names its own): the label is periodic
        in them, so the model is too."""
        params = {k: v for k, v in self.template.get_params(deep=False).items() if k != "system"}
        if self.label_options.get("modulo_period") and params.get("periodic") is None:
            params["periodic"] = dict(self.system.periodic)
        return params

    def new_model(self) -> StabilitySurrogate:
        """An unfitted surrogate with this learner's settings (the template's hyperparameters, the system,
        the horizon its labels answer and their kind, periodic inputs where the labels are wrapped): what
        each fit starts from."""
        return StabilitySurrogate(**{**self._model_params(), "system": self.system, "horizon": self.label_horizon,
                                     "kind": self.kind})

    def _fit(self, model: StabilitySurrogate, z, y, warm: bool, epochs: int | None = None) -> float:
        """Fit ``model`` (for ``epochs`` when given, else its own); returns the seconds taken."""
        t = time.perf_counter()
        keep = model.epochs
        if epochs is not None:
            model.set_params(epochs=int(epochs))
        try:
            with progress_bar(self.progress, 1, f"training ({len(z)} points)", unit="fit") as bar:
                model.fit(z, y, warm_start=warm)
                bar.update(1)
        finally:
            model.set_params(epochs=keep)
        return time.perf_counter() - t

    # ------------------------------------------------------------------ the loop
    def run(self, label_budget: int, batch_size: int = 500, max_rounds: int = 100):
        """Run (or resume) the loop until the budget is spent or validation stops improving.

        Parameters
        ----------
        label_budget : int
            Trajectories to simulate for training data (forward labels + reverse runs).
        batch_size : int
            Forward labels per round after round 0 (at most half the labels used so far, so
            the first rounds are smaller).
        max_rounds : int
            Upper bound on rounds.

        Returns
        -------
        (StabilitySurrogate, History)
        """
        label_budget = positive_int("label_budget", label_budget)
        if label_budget < 50:
            raise ValueError(f"label_budget must be at least 50, got {label_budget}")
        batch_size = positive_int("batch_size", batch_size)
        self._batch_size = batch_size  # part of the settings a resumed run must share
        store = RoundStore(self.workdir) if self.workdir is not None else None
        if store is not None and store.exists():
            state = store.load_state(self._load_model, self.scale, check=self._check_state)
            state.label_budget = label_budget
        else:
            state = self._start(label_budget)
            self._save(store, state)
        while not self._stop(state, max_rounds):
            self._round(state, batch_size, max_rounds)
            self._save(store, state)
        if self.final_epochs is not None and not state.history.final_fit:
            self._final_fit(state)
            self._save(store, state)
        model, history = state.model, state.history
        model.metadata_["active_learning"] = {"labels_used": state.labels_used, "rounds": state.round,
                                              "stopped": history.stopped,
                                              "validation": history.rounds[-1]["val_uniform"],
                                              "validation_band": history.rounds[-1]["val_band"]}
        self.data_ = {"z": state.z, "y": state.y, "source": state.source}
        self.validation_ = state.validation
        return model, history

    # ------------------------------------------------------------------ rounds
    def _load_model(self, path) -> StabilitySurrogate:
        """A checkpoint's model with this learner's hyperparameters."""
        model = StabilitySurrogate.load(path, system=self.system)
        model.set_params(**self._model_params())
        model.set_params(horizon=self.label_horizon, kind=self.kind)  # the horizon its labels answer
        return model

    def _start(self, label_budget: int) -> LearnerState:
        """Round 0: the validation sets, reverse-time runs and a uniform design, the first model."""
        dim = self.system.dim
        self.oracle.round = 0
        rng = np.random.default_rng([self.seed, 0])
        val = {  # labelled once
            "uniform": uniform_test_set(self.label_fn, self.lower, self.upper, self.n_val, rng),
            "band": band_test_set(self.label_fn, self.lower, self.upper, self.n_val_band, rng,
                                  stable=None if self.band_crossings is None else reverse_time_ends(
                                      self.system, self.ellipsoid, self.horizon, self.band_crossings, rng),
                                  crossings=self.band_crossings),
        }
        n_rev = max(8, int(self.reverse_fraction * label_budget / 2))
        n_uni = max(20, int(self.initial_fraction * label_budget))
        seeds = SurfaceSeeds(dim, self.scale)
        s_dirs = self.ellipsoid.to_sphere(self.ellipsoid.sample_surface(n_rev, seed=self.seed))
        rz, rend, rep = self._reverse(s_dirs)
        seeds.add(s_dirs, rend, rep=rep)
        uz = uniform_points(self.lower, self.upper, n_uni, rng)
        t = time.perf_counter()
        uy, _, u_along, ok = self.oracle(uz, "labelling (initial)", source="uniform", along=True)
        label_s = time.perf_counter() - t
        state = LearnerState(
            round=0, labels_used=n_rev + n_uni, label_budget=label_budget, z=np.zeros((0, dim)),
            y=np.zeros(0, bool), source=np.zeros(0, np.int8), seeds=seeds, validation=val,
            model=self.new_model(), history=History(), best=0.0, stale=0,
            base_z=np.zeros((0, dim)), base_y=np.zeros(0, bool),
        )
        state.add(rz, np.ones(len(rz), bool), "reverse")
        state.add(uz[ok], uy[ok], "uniform")
        if u_along is not None:
            state.add(*u_along, "along")
        train_s = self._fit(state.model, state.z, state.y, warm=False)
        rec = self._record(state, label_s, train_s, n_rev)
        state.history.rounds.append(rec)
        state.best = rec["val_band"]["accuracy"]
        if self.baseline:
            self._baseline_step(state)
        return state

    def _stale(self, state: LearnerState) -> bool:
        """Whether the band validation accuracy has not improved for ``patience`` rounds (never without one)."""
        return self.patience is not None and state.stale >= self.patience

    def _stop(self, state: LearnerState, max_rounds: int) -> bool:
        """Whether the run is done; if so, say why in ``state.history.stopped``."""
        used, label_budget, why = state.labels_used, state.label_budget, ""
        if used >= label_budget:
            why = (f"label budget of {label_budget} spent" if used == label_budget else
                   f"the checkpoint had already used {used} labels, more than the budget of {label_budget}")
        elif self._stale(state):
            why = f"band validation accuracy did not improve for {self.patience} rounds"
        elif state.round >= max_rounds:
            why = f"max_rounds = {max_rounds} reached"
        if why:
            state.history.stopped = why
        return bool(why)

    def _round(self, state: LearnerState, batch_size: int, max_rounds: int) -> None:
        """One round: adaptive reverse-time seeds, an acquired batch, a warm-started fit."""
        dim = self.system.dim
        state.round += 1
        self.oracle.round = state.round
        rnd, used, model, seeds = state.round, state.labels_used, state.model, state.seeds
        state.history.final_fit = False
        rng = np.random.default_rng([self.seed, rnd])
        left = state.label_budget - used
        n_seed_runs = min(left // 2, max(0, int(self.reverse_fraction * batch_size * self.seed_every)))
        if rnd % self.seed_every:
            n_seed_runs = 0
        # early rounds are small: a batch never exceeds half the labels so far, so the model
        # is retrained often while it still learns a lot from each label
        n_fwd = min(left - n_seed_runs, batch_size, max(1, used // 2))
        t = time.perf_counter()
        # adaptive reverse-time seeding
        rz = np.zeros((0, dim))
        if n_seed_runs > 0 and len(seeds) >= 2:
            seeds.set_uncertainty(self._seed_uncertainty(model, seeds.rep))
            new_s = seeds.propose(n_seed_runs)
            if len(new_s):
                rz, rend, rep = self._reverse(new_s)
                seeds.add(new_s, rend, rep=rep)
                n_seed_runs = len(new_s)
            else:
                n_seed_runs = 0
        else:
            n_seed_runs = 0
        # acquisition over a fresh pool
        pool = sobol_points(self.lower, self.upper, self.pool_size, seed=int(rng.integers(2**31)))
        if self.reverse_pool:  # stable states from the whole stable set, near its boundary
            ends = reverse_time_ends(self.system, self.ellipsoid, self.horizon, self.reverse_pool, rng)
            pool = np.vstack([pool, ends])
        pool = np.vstack([pool, near_boundary(model, pool, self.pool_size // 2, rng)])
        score = acquisition_scores(model, pool, self.acquisition)
        top = np.argsort(-score)[: max(10 * n_fwd, 1)]
        zs = (pool[top] - self.lower) / self.scale * 2 - 1
        avoid = (state.z - self.lower) / self.scale * 2 - 1
        radius = 0.5 / max(n_fwd, 1) ** (1.0 / max(dim - 1, 1))
        pick = top[select_diverse(zs, score[top], n_fwd, radius, avoid=avoid)]
        nz = pool[pick]
        ny, _, n_along, ok = self.oracle(nz, f"labelling (round {rnd})", along=True)
        label_s = time.perf_counter() - t
        n_before = len(state.z)
        state.add(rz, np.ones(len(rz), bool), "reverse")
        state.add(nz[ok], ny[ok], "acquired")
        if n_along is not None:
            state.add(*n_along, "along")
        state.labels_used = used + n_seed_runs + len(nz)
        fz, fy = state.replay_sample(n_before, self.replay, np.random.default_rng([self.seed, rnd, 11]))
        train_s = self._fit(model, fz, fy, warm=True, epochs=self.round_epochs)
        rec = self._record(state, label_s, train_s, n_seed_runs)
        state.history.rounds.append(rec)
        acc = rec["val_band"]["accuracy"]
        if acc > state.best + self.min_improvement:
            state.best, state.stale = acc, 0
        else:
            state.stale += 1
        last = state.labels_used >= state.label_budget or self._stale(state) or rnd >= max_rounds
        if self.baseline and (rnd % self.baseline_every == 0 or last):
            self._baseline_step(state)

    def _final_fit(self, state: LearnerState) -> None:
        """The longer last fit (``final_epochs``) on all the data, recorded as a last entry."""
        secs = self._fit(state.model, state.z, state.y, warm=True, epochs=self.final_epochs)
        state.history.final_fit = True
        rec = self._record(state, 0.0, secs, 0)
        rec["final_fit_epochs"] = self.final_epochs
        state.history.rounds.append(rec)

    # ------------------------------------------------------------------ pieces
    def _record(self, state: LearnerState, label_s, train_s, n_rev) -> dict:
        ev = evaluate(state.model, state.validation)
        undecided, outcomes = self.oracle.take_counts()
        return {
            "round": state.round,
            "labels_used": int(state.labels_used),
            "n_points": int(len(state.z)),
            "n_stable": int(state.y.sum()),
            "val_uniform": ev["uniform"],
            "val_band": ev["band"],
            "label_seconds": round(label_s, 3),
            "train_seconds": round(train_s, 3),
            "reverse_runs": int(n_rev),
            "undecided": int(undecided),  # labels whose runs ended numerically: not trained on
            "outcomes": dict(sorted(outcomes.items())),  # why the round's forward runs stopped
        }

    def _baseline_step(self, state: LearnerState) -> None:
        """Uniform random labels up to ``labels_used``, a fresh model on them, evaluated like the learner's."""
        need = state.labels_used - len(state.base_z)
        if need > 0:
            rng = np.random.default_rng([self.seed, state.round, 7])
            nz = uniform_points(self.lower, self.upper, need, rng)
            ny, _, _, ok = self.oracle(nz, "labelling (baseline)", source="baseline")
            state.base_z, state.base_y = np.vstack([state.base_z, nz[ok]]), np.concatenate([state.base_y, ny[ok]])
        m = self.new_model()
        self._fit(m, state.base_z, state.base_y, warm=False)
        ev = evaluate(m, state.validation)
        state.history.baseline.append({"round": state.round, "labels_used": int(len(state.base_z)),
                                       "val_uniform": ev["uniform"], "val_band": ev["band"]})

    def _settings(self) -> dict:
        """What a checkpoint must share with the run that resumes it."""
        out = {"fingerprint": self.system.fingerprint, "kind": self.kind, "horizon": self.horizon, "seed": self.seed}
        if self.kind == "roa":
            out["roa_horizon"] = self.roa_horizon
        if getattr(self, "_batch_size", None) is not None:
            out["batch_size"] = self._batch_size
        out["along"] = list(self.along)
        out["replay"] = self.replay
        out["band_crossings"], out["reverse_pool"] = self.band_crossings, self.reverse_pool
        return out

    def _save(self, store, state: LearnerState) -> None:
        if store is not None:
            store.save_state(state, self._settings())

    def _check_state(self, meta: dict) -> None:
        for key, mine in self._settings().items():
            if key in ("batch_size", "roa_horizon") and key not in meta:
                continue  # a checkpoint written before these were recorded
            if meta.get(key, _UNRECORDED.get(key)) != mine:  # what a run did before the setting was recorded
                raise ValueError(
                    f"checkpoint in {self.workdir} was made with {key} = {meta.get(key)!r}, this run has {mine!r}"
                )
