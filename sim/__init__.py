"""cbnirl.sim: the physical side, with no probability (docs/architecture.md, "Layers").

Worlds and their geometry, coordinate-free features, roadmaps, the projection of a demonstration,
expert demonstrations, MuJoCo scenes, the UR5e and the SQP trajectory optimiser.
:mod:`~.registry` lists every kind of world behind one ``World`` protocol; :mod:`~.geometry` and
:mod:`~.errors` are shared. Sub-packages: ``plane`` (2D), ``tool`` (5D tool poses), ``pipe``
(the clamp task), ``peg`` (the screwdriver task), ``arm`` (the UR5e) and ``sqp`` (SQP legs).
"""
