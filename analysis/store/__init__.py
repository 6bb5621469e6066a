"""cbnirl.analysis.store."""
