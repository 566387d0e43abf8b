"""Per-sample outcome of an integration: one code per trajectory, never an exception."""

from __future__ import annotations

import enum

__all__ = ["Status"]


class Status(enum.IntEnum):
    """Why a trajectory stopped.  Values are stored per sample in ``Solution.status``."""

    RUNNING = -1
    FINISHED = 0
    EVENT = 1
    ESCAPED = 2
    NONFINITE = 3
    MAX_STEPS = 4
    STEP_TOO_SMALL = 5

    @property
    def message(self) -> str:
        return _MESSAGES[self]


_MESSAGES = {
    Status.RUNNING: "still running (internal state)",
    Status.FINISHED: "reached the final time",
    Status.EVENT: "a terminal event fired (e.g. entered the initial region)",
    Status.ESCAPED: "left the escape box: counted as diverged",
    Status.NONFINITE: "the state or its derivative became NaN or infinite",
    Status.MAX_STEPS: "maximum number of steps reached; increase max_steps",
    Status.STEP_TOO_SMALL: "step size fell below the floor (stiff or singular dynamics)",
}
