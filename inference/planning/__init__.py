"""cbnirl.inference.planning."""
