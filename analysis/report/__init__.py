"""cbnirl.analysis.report: the self-contained HTML posterior report and every figure.

:mod:`~.html` writes ``report.html`` and prints the summary; :mod:`~.figures` draws the trace,
rank, subgoal-count, co-assignment and world figures of a run; :mod:`~.world_plots` draws 2D
worlds, roadmaps, demonstrations and predictions; :mod:`~.arm_plots` the 3D pipe figures.
"""
