"""Plants from their collector networks: descriptions, frequency scans and the eq. 8 fit, reduction
to ports, machine equivalents, and their reports and plots.  Imports the layers below it
(:mod:`solvers.ode`, :mod:`solvers.plant`), not :mod:`solvers.faults`."""
