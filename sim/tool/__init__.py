"""cbnirl.sim.tool."""
