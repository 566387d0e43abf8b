"""Faults: the fault-on and post-fault plants and the switches between them, ground-truth clearing
windows and the one CCT rule, and guided clearing.  Imports the layers below it
(:mod:`solvers.ode`, :mod:`solvers.region`, :mod:`solvers.plant`), not :mod:`solvers.network`."""
