"""cbnirl.analysis."""
