"""cbnirl.sim.tool: the 5D tool-pose space that the clamp and screwdriver worlds share.

:mod:`~.space` (pose vectors ``[x, y, z, w u]`` and their metric), :mod:`~.centerline` (the
centre line and the pipe features about it), :mod:`~.world` (what every tool world shares),
:mod:`~.roadmap` (tool-pose roadmaps), :mod:`~.demo` (tool demonstration files) and
:mod:`~.scene` (a free-floating tool against static geoms in MuJoCo).
"""
