"""cbnirl.sim.plane: the 2D worlds of the paper's Fig. 3 and 4.

:mod:`~.worlds` (``walls`` and ``passage`` worlds and their JSON form), :mod:`~.builtins` (the
semicircle and the sinusoidal passages), :mod:`~.features` (coordinate-free features),
:mod:`~.roadmap` (roadmaps about a guidance path), :mod:`~.projection` (a demonstration onto a
roadmap), :mod:`~.demos` (expert and reference paths, demonstration files), :mod:`~.envs` and
:mod:`~.agents` (Gymnasium environments and agents).
"""
