"""cbnirl.models: the model as pure array math, with no worlds, files or samplers
(docs/architecture.md, "Layers").

:mod:`~.problem` (the :class:`~.problem.Problem` container), :mod:`~.mdp` (constraint masks and
the truncated transitions of eq. 2), :mod:`~.value_iteration` and :mod:`~.qtables` (Q* of every
constraint and subgoal), :mod:`~.constraints` (candidate features, the grid F), :mod:`~.layout`
(which Q-table row is which constraint), :mod:`~.partitions` (the truncated CRP / Pitman-Yor
prior), :mod:`~.model` (the NumPyro model), :mod:`~.variants` (the registry of model variants)
and :mod:`~.maxent` (MaxEnt IRL's passes).
"""
