"""cbnirl.analysis.experiments: the paper's experiments as sweep tasks, and their tables and
figures.

Each task function takes JSON-able arguments and returns a JSON-able dict, everything seeded, so
that :func:`cbnirl.analysis.jobs.sweep.run_sweep` can run it on a process pool or Ray; the thin
``paper_repro/`` scripts only list tasks and summarise their results. :mod:`~.plane` holds the 2D
tasks of Fig. 3 and 4 and :mod:`~.fig4` their rows and figures; :mod:`~.table1` the clamp task of
Table 1; :mod:`~.screwdriver` and :mod:`~.screwdriver_figure` the screwdriver insertion;
:mod:`~.scripts` what every script shares (options from an ``Args`` dataclass, summaries with
provenance). docs/extending.md says how to add a figure.
"""
