"""Training defaults shared by the ``roa train`` command and the benchmarks."""

from solvers.faults.scenario import SYSTEMS as _SYSTEMS
from surrogate.screen import SCREEN_EPOCHS

from .evaluation import BAND_CROSSINGS

__all__ = ["DEFAULT_BUDGET", "DEFAULT_BATCH", "TRAIN_HIDDEN", "TRAIN_BATCH_SIZE", "ROUND_EPOCHS", "FINAL_EPOCHS",
           "SYSTEMS", "DEFAULT_KIND", "MAX_FALSE_STABLE", "CONFIDENCE", "ALONG_TIMES", "HIGH_DIM", "ALONG_MAX_DIM",
           "HIGH_DIM_BATCH", "HIGH_DIM_FINAL_EPOCHS", "HIGH_DIM_SCREEN_EPOCHS", "LOOKAHEAD", "PATIENCE", "VAL_BAND", "HIGH_DIM_VAL_BAND", "defaults_for", "resolve_auto"]

#: Training labels of ``roa train`` (forward runs + reverse runs).
DEFAULT_BUDGET = 20000
#: Labels per active-learning round.
DEFAULT_BATCH = 1000
#: Hidden layers of each ensemble member trained by ``roa train``: wide enough for the seed case's
#: boundary band (the comparison with 32 units and the query rates: benchmarks/README.md).
TRAIN_HIDDEN = (48, 48, 48)
#: Points per member per optimisation step: from 256 on, an epoch costs about the same on one
#: core (the step is compute-bound), 128 costs several times more.
TRAIN_BATCH_SIZE = 256
#: Epochs of each warm-started round (round 0's cold fit uses the estimator's ``epochs``).  On the
#: seed case (batches of 256) 10 epochs left the band validation accuracy at 95.7 % (stopped at
#: 16,730 labels), 25 reach 97.7 % at 20,000 labels, as 60 epochs of batches of 128 did.
ROUND_EPOCHS = 25
#: Epochs of the last, longer fit after the rounds.
FINAL_EPOCHS = 100
#: The systems of a case a command works on (``--system``), the first the default: the plant
#: recipes' systems (:data:`solvers.SYSTEMS`); see :func:`sampling.systems.system_for_case`.
SYSTEMS = _SYSTEMS
#: The training label of each system: reaching A_ini within the horizon for the steady plant,
#: settling after clearing (``roa``, 10 s) for the post-fault plant.
DEFAULT_KIND = {"pre-fault": "tlroa", "post-fault": "roa"}
#: Target false-stable rate of the conservative threshold, and the confidence it holds with on
#: fresh points (:func:`surrogate.threshold.conservative_threshold`): the rate alone is met on the
#: validation points, the confidence makes it hold on fresh ones (each case's threshold and test
#: bound: README, benchmarks/README.md).
MAX_FALSE_STABLE = 0.01
CONFIDENCE = 0.95

#: Times after the start at which ``roa train`` also labels the states a run passes [s]
#: (:class:`sampling.learner.ActiveLearner`'s ``along``): six over the first 0.15 s, where a run
#: from near the boundary is still near it.  At d = 8 (20,000 labelled points, one cold fit,
#: ``benchmarks/along_labels.py``) six times over 0.15 s raise the band accuracy most; longer
#: spans add states that have left the boundary (benchmarks/README.md).
ALONG_TIMES = (0.025, 0.05, 0.075, 0.1, 0.125, 0.15)
#: Smallest dimension at which ``roa train`` defaults to the along labels and the settings below.
HIGH_DIM = 6
#: Largest dimension with the along labels by default: at d = 12 (five strings) they left the band
#: accuracy where it was (56.85 % against 54.9 %) and the conservative threshold, calibrated on
#: validation points near the few crossings a band there has, did not hold on the test band
#: (false-stable bound 10.1 % against 0.29 % without them).
ALONG_MAX_DIM = 10
#: Labels per round from :data:`HIGH_DIM` on: with along labels the fits over four to five times
#: as many training points dominate, and half as many rounds halve them (d = 8: band 85.4 % in
#: 256 s against 86.25 % in 471 s with 1,000 per round and 100 final epochs).
HIGH_DIM_BATCH = 2000
#: Epochs of the last fit from :data:`HIGH_DIM` on.
HIGH_DIM_FINAL_EPOCHS = 40


#: The surrogate reads each point as the system's state after this look ahead [s]
#: (``StabilitySurrogate``'s ``lookahead``, 20 RK4 steps), through a staged system's switches too.
#: Seed case (``benchmarks/bench_dimension.py --roa-train --dims 4``): band accuracy 97.75 % in 98 s
#: without it, 99.95 % in 46 s with it (patience stops the run at 7,580 labels).
LOOKAHEAD = 0.3
#: Rounds without a better band validation accuracy before ``roa train`` stops early, below
#: :data:`HIGH_DIM`; from it on the label budget alone ends a run.  At d = 12 a band of 4,000
#: validation points spreads around few crossings of a boundary whose stable side is 0.4 % of the
#: box, and stalls while the model still improves elsewhere: patience stopped at 9,792 of 20,000
#: labels (132 s), and verified queries then sent 58 % of band and 99.6 % of uniform points to the
#: solver; the whole budget (220 s) sent 4.95 % and 0.06 %
#: (``benchmarks/bench_dimension.py --roa-train --compare 095af7d --dims 6,8,12``).
PATIENCE = 3
#: Band validation points of the learner (patience, threshold and verification margin).
VAL_BAND = 1000
#: The same from :data:`HIGH_DIM` on: the verification margin may leave at most 0.05 % of answers wrong,
#: none of 1,000 points and two of 4,000, and a surrogate right on 99.6 % of band points errs on few
#: (d = 8 with 4,000, ``benchmarks/bench_verify.py --slack-sweep``: 1.8 % of band points to the solver).
HIGH_DIM_VAL_BAND = 4000


#: Training points per kind of a model's screen (:func:`sampling.screening.add_screen`) below
#: :data:`HIGH_DIM`: the more the screen learns from, the closer to the boundary it is sure, at a
#: cost to the main job.  ``roa train --case seed``: with 20,000 the screen answers 92.3 % of the
#: uniform test points and 17.6 % of the band's, distilled in 8 s of a 35 s run; with 4,000, 77.3 %
#: and 1.2 %, in 2 s of 30 s.
SCREEN_FIT = 20_000
#: The same from :data:`HIGH_DIM` on, where the look ahead costs most and the runs take minutes:
#: with 50,000 rather than 10,000, 97.1 % rather than 95.9 % of the uniform test points at d = 8
#: and 99.0 % rather than 92.6 % at d = 12 (``roa train`` with each; the screen then takes 31 s
#: and 44 s of the runs).
HIGH_DIM_SCREEN_FIT = 50_000
#: Where along the look ahead a model's screens read its points below :data:`HIGH_DIM`, as shares of
#: its RK4 steps (:func:`sampling.screening.add_screen`): the plain point alone.  On the seed plant's
#: run, :data:`HIGH_DIM_SCREEN_AT` answered 1.64 M rather than 1.04 M uniform queries/s and 248,000
#: rather than 165,000 band queries/s, with the same answers, but its screens took 45 s rather than
#: 15 s of the main job (``benchmarks/screen_cascade.py``, then ``bench_query.py``: benchmarks/README.md),
#: and the post-fault plant's clearing-time estimate, which pays a look ahead's fixed cost per call,
#: would call it once more.
SCREEN_AT = (0.0,)
#: The same from :data:`HIGH_DIM` on, where a band query pays 20 RK4 steps of a 4- or 6-port plant:
#: screens on the plain point and after 5, 10 and 15 of the 20 steps (:mod:`surrogate.cascade`).
#: On a solver-found band at d = 8 a screen after 2, 5 and 10 steps is sure of 24, 44 and 80 % of the
#: points, at d = 12 after 5, 10 and 15 steps of 26, 58 and 88 %, none of them otherwise than the
#: model (one 64 x 64 network each, 60 epochs on 100,000 points of each kind of
#: :func:`sampling.screening.screen_points`; the plain screen: 1.5 % and 0.1 %).
HIGH_DIM_SCREEN_AT = (0.0, 0.25, 0.5, 0.75)
#: Each screen's training epochs from :data:`HIGH_DIM` on (below it ``surrogate.screen.SCREEN_EPOCHS``,
#: 60), where each of the four screens learns from 320,000-350,000 points: with 30 rather than 60 a
#: screen trains in 15-18 s rather than 33-36 s (about 65 s less of ``roa train`` at d = 8 and at
#: d = 12), and band queries answer 76,000 rather than 85,000/s at d = 8 and 29,500 rather than
#: 30,800/s at d = 12, with the same answers (``benchmarks/screen_cascade.py``, then
#: ``bench_query.py``: benchmarks/README.md).
HIGH_DIM_SCREEN_EPOCHS = 30
#: Held-out points that calibrate a screen, per kind (uniform, band from uniform seeds, band from
#: training points, band from reverse-time ends): the screen answers nowhere a stable point of these
#: lies beyond its edge.  A small run takes fewer (:func:`budget_settings`).
SCREEN_POINTS = 10_000


#: Fresh reverse-time runs per round whose stable states join the acquisition pool
#: (``ActiveLearner``'s ``reverse_pool``), at every dimension: at d = 12 the stable set is 0.4 % of
#: the box, and a uniform pool of 20,000 points holds about 80 stable ones; at d = 4 the
#: post-fault plant's band accuracy on a band of 1,000 crossings went from 98.75 % to 99.60 % with
#: them (benchmarks/README.md).  At most a twentieth of a run's label budget
#: (:func:`budget_settings`), as the bands' crossings.
REVERSE_POOL = 1000


def defaults_for(system) -> dict:
    """``roa train``'s settings that depend on the system: ``batch_size``, ``final_epochs``, ``along``,
    ``lookahead``, ``n_val_band``, ``patience``, ``screen_fit``, ``band_crossings``, ``reverse_pool``,
    ``screen_at``, ``screen_epochs``.

    :data:`~sampling.evaluation.BAND_CROSSINGS` crossings in the validation and test bands at
    every dimension.

    :data:`SCREEN_AT` and ``surrogate.screen.SCREEN_EPOCHS`` below :data:`HIGH_DIM`, :data:`HIGH_DIM_SCREEN_AT`
    and :data:`HIGH_DIM_SCREEN_EPOCHS` from it on.

    :data:`LOOKAHEAD` for every system (a staged one's look ahead crosses its switches as the
    integrator does: :meth:`solvers.ODESystem.lookahead_state`).
    Below dimension :data:`HIGH_DIM`: :data:`DEFAULT_BATCH`, :data:`FINAL_EPOCHS`, no along labels,
    :data:`VAL_BAND` band validation points and :data:`PATIENCE` (the seed case's figures).  From it
    on: :data:`HIGH_DIM_BATCH`, :data:`HIGH_DIM_FINAL_EPOCHS`, :data:`HIGH_DIM_VAL_BAND`, no
    patience (the budget ends the run), and up to
    :data:`ALONG_MAX_DIM` :data:`ALONG_TIMES` where the system has one stage (the states passed in a
    later stage are no starts of the same system).  Measured side by side with the settings before
    the look ahead: ``benchmarks/bench_dimension.py --roa-train``.
    """
    one_stage = int(getattr(system, "n_stages", 1)) == 1
    lookahead = LOOKAHEAD
    if system.dim < HIGH_DIM:
        return {"batch_size": DEFAULT_BATCH, "final_epochs": FINAL_EPOCHS, "along": (), "lookahead": lookahead,
                "n_val_band": VAL_BAND, "patience": PATIENCE, "screen_fit": SCREEN_FIT, "band_crossings": BAND_CROSSINGS,
                "reverse_pool": REVERSE_POOL, "screen_at": SCREEN_AT, "screen_epochs": SCREEN_EPOCHS}
    along = one_stage and system.dim <= ALONG_MAX_DIM
    return {"batch_size": HIGH_DIM_BATCH, "final_epochs": HIGH_DIM_FINAL_EPOCHS,
            "along": ALONG_TIMES if along else (), "lookahead": lookahead, "n_val_band": HIGH_DIM_VAL_BAND,
            "patience": None, "screen_fit": HIGH_DIM_SCREEN_FIT, "band_crossings": BAND_CROSSINGS,
            "reverse_pool": REVERSE_POOL, "screen_at": HIGH_DIM_SCREEN_AT,
            "screen_epochs": HIGH_DIM_SCREEN_EPOCHS}


def budget_settings(auto: dict, labels: int) -> dict:
    """The settings of :func:`defaults_for` that shrink with a small run, for a run of ``labels`` labels
    (its label budget, or the rows a refit trains on), so that it does not spend most of its time on
    them; the default budget of 20,000 labels takes every default whole.

    * ``band_crossings``: the validation and test bands' crossings, at most a twentieth of the labels
      (at least 50; each crossing costs a dozen bisection labels);
    * ``reverse_pool``: reverse-time runs per round for the acquisition pool, at most a twentieth;
    * ``screen_fit``: the screen's training points per kind, at most five per label (at least 2,000);
    * ``screen_cal``: the screen's held-out points per kind (:data:`SCREEN_POINTS`), as many;
    * ``screen_at``, ``screen_epochs``: where the screens read the look ahead and their epochs, as
      given (they do not shrink).
    """
    labels = int(labels)
    return {"band_crossings": int(min(auto["band_crossings"], max(50, labels // 20))),
            "reverse_pool": int(min(auto["reverse_pool"], labels // 20)),
            "screen_fit": int(min(auto["screen_fit"], max(2000, 5 * labels))),
            "screen_cal": int(min(SCREEN_POINTS, max(2000, 5 * labels))), "screen_at": tuple(auto["screen_at"]),
            "screen_epochs": int(auto["screen_epochs"])}


def resolve_auto(value, default):
    """``default`` where ``value`` is the string ``"auto"`` (an option left to :func:`defaults_for`), else ``value``."""
    return default if isinstance(value, str) and value == "auto" else value
