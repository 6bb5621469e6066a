"""cbnirl.sim.peg."""
