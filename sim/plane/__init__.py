"""cbnirl.sim.plane."""
