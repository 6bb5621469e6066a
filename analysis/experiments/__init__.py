"""cbnirl.analysis.experiments: the paper's experiments as sweep tasks, and their tables and
figures.

Each task function takes JSON-able arguments and returns a JSON-able dict, everything seeded, so
that :func:`cbnirl.analysis.jobs.sweep.run_sweep` can run it on a process pool or Ray; the thin
``paper_repro/`` scripts only list tasks and summarise their results. One module per paper artefact,
holding its tasks, rows and figure: :mod:`~.fig3`, :mod:`~.fig4_left`, :mod:`~.fig4_right`,
:mod:`~.table1` (the clamp task) and :mod:`~.screwdriver` (the insertion); :mod:`~.plane` the
2D trials that Fig. 3 and 4 share; :mod:`~.scripts` what every script shares (options from an
``Args`` dataclass, summaries with provenance). docs/extending.md says how to add a figure.
"""
