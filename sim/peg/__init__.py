"""cbnirl.sim.peg: the screwdriver-insertion world (paper Fig. 5 left) in tool-pose space.

:mod:`~.board` (pegboards: JSON form, validation, built-ins ``train`` and ``test``),
:mod:`~.world` (the peg world about the target hole's axis), :mod:`~.demo` (the expert),
:mod:`~.poses` (random initial poses), :mod:`~.scene` and :mod:`~.screwdriver` (the shaft against
the board in MuJoCo).
"""
