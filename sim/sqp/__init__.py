"""cbnirl.sim.sqp.solver."""
