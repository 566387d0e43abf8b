"""Region algorithms on any :class:`~solvers.ode.system.ODESystem`: the Lyapunov initial ellipsoid,
reverse-time TLRoA and the forward labels.  Imports only :mod:`solvers.ode`."""
