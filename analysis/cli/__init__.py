"""cbnirl.analysis.cli: the ``cbnirl`` command line (entry point ``cli.main:main``)."""
