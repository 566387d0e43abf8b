"""Training defaults shared by the ``roa train`` command and the benchmarks."""

__all__ = ["DEFAULT_BUDGET", "DEFAULT_BATCH", "TRAIN_HIDDEN", "TRAIN_BATCH_SIZE", "ROUND_EPOCHS", "FINAL_EPOCHS",
           "SYSTEMS", "DEFAULT_KIND", "MAX_FALSE_STABLE", "CONFIDENCE"]

#: Training labels of ``roa train`` (forward runs + reverse runs).
DEFAULT_BUDGET = 20000
#: Labels per active-learning round.
DEFAULT_BATCH = 1000
#: Hidden layers of each ensemble member trained by ``roa train``: wide enough for the seed case's
#: boundary band (97.6 % vs 96.5 % with 32 units on the same 26k labels), still > 1.5 M queries/s.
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
#: The systems of a case a command works on (``--system``), the first the default; see
#: :func:`sampling.systems.system_for_case`.
SYSTEMS = ("pre-fault", "post-fault")
#: The training label of each system: reaching A_ini within the horizon for the steady plant,
#: settling after clearing (``roa``, 10 s) for the post-fault plant.
DEFAULT_KIND = {"pre-fault": "tlroa", "post-fault": "roa"}
#: Target false-stable rate of the conservative threshold, and the confidence it holds with on
#: fresh points (:func:`surrogate.threshold.conservative_threshold`).  On the seed case (about 500
#: unstable band validation points) the rate alone, 1 %, put the threshold at 0.599 and the test
#: set's band bound at 2.5 %; with 95 % confidence the threshold is 0.667 and the bound 1.9 %.
MAX_FALSE_STABLE = 0.01
CONFIDENCE = 0.95
