"""cbnirl.sim.sqp: TrajOpt-style SQP of one leg of the arm (docs/architecture.md, "SQP planner
(arm)").

:func:`cbnirl.sim.sqp.solver.plan_leg` is the entry point; :mod:`~.problem` holds its types,
:mod:`~.rows` the linearised constraint rows, :mod:`~.qp` the QPs and merits, :mod:`~.features`
the pipe features in torch, and :mod:`~.proxqp` loads the proxsuite build that gives the same
answer twice.
"""
