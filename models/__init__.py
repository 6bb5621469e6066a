"""cbnirl.models."""
