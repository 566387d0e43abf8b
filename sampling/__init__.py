"""The active-learning loop that joins solvers and surrogate: designs, pools, acquisition, rounds."""
