"""cbnirl.sim."""
