"""cbnirl.inference."""
