"""Training defaults shared by the ``roa train`` command and the benchmarks."""

__all__ = ["DEFAULT_BUDGET", "DEFAULT_BATCH", "TRAIN_HIDDEN", "FINAL_EPOCHS", "SYSTEMS", "DEFAULT_KIND"]

#: Training labels of ``roa train`` (forward runs + reverse runs).
DEFAULT_BUDGET = 20000
#: Labels per active-learning round.
DEFAULT_BATCH = 1000
#: Hidden layers of each ensemble member trained by ``roa train``: wide enough for the seed case's
#: boundary band (97.6 % vs 96.5 % with 32 units on the same 26k labels), still > 1.5 M queries/s.
TRAIN_HIDDEN = (48, 48, 48)
#: Epochs of the last, longer fit after the rounds.
FINAL_EPOCHS = 150
#: The systems of a case a command works on (``--system``), the first the default; see
#: :func:`sampling.models.system_for_case`.
SYSTEMS = ("pre-fault", "post-fault")
#: The training label of each system: reaching A_ini within the horizon for the steady plant,
#: settling after clearing (``roa``, 10 s) for the post-fault plant.
DEFAULT_KIND = {"pre-fault": "tlroa", "post-fault": "roa"}
