"""cbnirl.analysis.jobs."""
