"""cbnirl.analysis.experiments.plane."""
