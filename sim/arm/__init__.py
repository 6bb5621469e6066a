"""cbnirl.sim.arm."""
