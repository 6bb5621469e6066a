"""cbnirl.inference.replay."""
