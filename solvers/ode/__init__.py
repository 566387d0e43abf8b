"""ODE numerics, the lowest layer of ``solvers``: systems and their box, the batched integrator and
its parts (tableaux, step-size control, step rules, statuses, events), executor batching and the
argument checks.  Imports nothing else of the project."""
