"""cbnirl.analysis.cli.main."""
