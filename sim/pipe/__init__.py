"""cbnirl.sim.pipe."""
