"""The converter plant: cases and their parts, the model as an ODE system, its right-hand-side
engines (fused, compiled) and the plain reference model.  Imports :mod:`solvers.ode` and
:mod:`solvers.region`."""
