"""cbnirl.analysis.jobs: the work behind each command and script, free of argument parsing.

:mod:`~.fit` (world and demonstration to a fitted run), :mod:`~.arm_fit` (the same on the clamp
task, with the arm's defaults), :mod:`~.precompute`, :mod:`~.predict` and :mod:`~.arm_predict`
(a run's task replayed in a new world), :mod:`~.arm_plan` and :mod:`~.arm_planners` (Table 1's
methods planned from sampled initial poses), and :mod:`~.sweep` with :mod:`~.executors`
(resumable sweeps of independent tasks on a process pool or Ray).
"""
