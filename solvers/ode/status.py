"""Per-sample outcome of an integration: one code per trajectory, never an exception."""

from __future__ import annotations

import enum

import numpy as np

__all__ = ["Status", "NUMERICAL", "numerical", "Outcome"]


class Status(enum.IntEnum):
    """Why a trajectory stopped.  Values are stored per sample in ``Solution.status``."""

    RUNNING = -1
    FINISHED = 0
    EVENT = 1
    ESCAPED = 2
    NONFINITE = 3
    MAX_STEPS = 4
    STEP_TOO_SMALL = 5
    #: Set by the labels' tolerance audit, never by the integrator (:func:`solvers.label_details`).
    TOLERANCE = 6

    @property
    def message(self) -> str:
        return _MESSAGES[self]


_MESSAGES = {
    Status.RUNNING: "still running (internal state)",
    Status.FINISHED: "reached the final time",
    Status.EVENT: "a terminal event fired (e.g. entered the initial region)",
    Status.ESCAPED: "left the escape box: counted as diverged",
    Status.NONFINITE: "the state or its derivative became NaN or infinite (an escape box counts divergence)",
    Status.MAX_STEPS: "maximum number of steps reached; increase max_steps",
    Status.STEP_TOO_SMALL: "step size fell below the floor (stiff or singular dynamics)",
    Status.TOLERANCE: "the label changed with the integrator's tolerance, down to the tightest one tried",
}

#: The outcomes that end a run for a numerical reason: a label from such a run is not decided.
NUMERICAL = frozenset({Status.NONFINITE, Status.MAX_STEPS, Status.STEP_TOO_SMALL, Status.TOLERANCE})


def numerical(codes) -> np.ndarray:
    """Whether each status code in ``codes`` is one of :data:`NUMERICAL` (a bool array)."""
    return np.isin(np.asarray(codes), [int(c) for c in NUMERICAL])


class Outcome(enum.IntEnum):
    """What a labelling run's end says of it: why it stopped, by cause (``LabelResult.outcome``, the store's
    ``outcome`` column).  An event names the outcome it proves (:attr:`solvers.Event.outcome`)."""

    UNKNOWN = -1             #: no forward run (a reverse run's sample; rows stored before outcomes were)
    SETTLED = 0              #: entered the initial region within the horizon
    NOT_SETTLED = 1          #: reached the horizon (or entered only after it)
    ESCAPED = 2              #: left the escape box
    POLE_SLIP = 3            #: settled at another pole (the plant's proof)
    UNREACHABLE = 4          #: cannot reach the initial region within the horizon (the plant's proof)
    SETTLED_ELSEWHERE = 5    #: in a copy of the initial region whole periods away (strict labels)
    PERIODIC_ORBIT = 6       #: converged onto a periodic orbit (the orbit watch)
    NONFINITE = 7            #: the state or its derivative became NaN or infinite
    STEP_LIMIT = 8           #: ``max_steps`` reached
    STEP_TOO_SMALL = 9       #: the step fell below its floor
    TOLERANCE = 10           #: the label changed with the tolerance down to the tightest one tried
    OTHER_EVENT = 11         #: an event that names no outcome of its own

    @property
    def text(self) -> str:
        """The outcome in words, lower case (``"pole slip"``)."""
        return self.name.lower().replace("_", " ")


#: The outcome of a run that stopped with each status other than ``EVENT`` (which its event names).
STATUS_OUTCOMES = {Status.FINISHED: Outcome.NOT_SETTLED, Status.ESCAPED: Outcome.ESCAPED,
                   Status.NONFINITE: Outcome.NONFINITE, Status.MAX_STEPS: Outcome.STEP_LIMIT,
                   Status.STEP_TOO_SMALL: Outcome.STEP_TOO_SMALL, Status.TOLERANCE: Outcome.TOLERANCE}
