"""cbnirl.sim.pipe: the clamp-passing world of Table 1 in tool-pose space.

:mod:`~.tube` (pipe files and the built-ins ``straight``, ``bend90``, ``bend180``,
``multibend``), :mod:`~.world` (the pipe world: start, approach waypoint, guidance path, goal at
the far end), :mod:`~.demo` (the expert demonstration) and :mod:`~.clamp` (the clamp-pipe MuJoCo
scene).
"""
