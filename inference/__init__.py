"""cbnirl.inference: from a world and one demonstration to a learned task, and back to motion
(docs/architecture.md, "Layers").

:mod:`~.problem` and :mod:`~.tool_problem` are where the physical layer (``cbnirl.sim``) meets
the math (``cbnirl.models``): roadmap, projection, candidate features and the grid F become a
:class:`~cbnirl.models.problem.Problem`. Sub-packages: ``sampler`` (blocked Gibbs and the
posterior), ``replay`` (a fit as a coordinate-free task, replayed in a new world), ``planning``
(a task as SQP legs of the arm) and ``baselines`` (MaxEnt, Deep MaxEnt, TO+MaxEnt, Dijkstra).
"""
