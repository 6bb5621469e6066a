"""cbnirl.sim.arm: the UR5e with the clamp at its flange.

:mod:`~.ur5e` (DH parameters and joint limits), :mod:`~.scene` (the MuJoCo scene: table, arm,
clamp, pipe), :mod:`~.kinematics` (pytorch-kinematics from the same MJCF), :mod:`~.tool_pose`,
:mod:`~.ik` and :mod:`~.ik_single` (inverse kinematics of the clamp pose),
:mod:`~.collision` (signed distances), :mod:`~.joint_rrt` (a joint-space RRT) and
:mod:`~.initial_poses` (the random initial poses of Table 1).
"""
