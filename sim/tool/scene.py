"""A free-floating tool against static geoms in MuJoCo: the scene both tool-pose worlds use.

:func:`free_tool_mjcf` writes a scene of static obstacle geoms and a tool on a free joint;
:class:`FreeToolScene` (the one mutable class here) moves the tool to tool poses (body origin,
z axis; :mod:`cbnirl.sim.tool.space`) and reports contacts. The clamp's scene
(:class:`~cbnirl.sim.pipe.clamp.ClampPipeScene`) and the screwdriver's
(:class:`~cbnirl.sim.peg.scene.ShaftBoardScene`) are this with their own geoms.
"""

from __future__ import annotations

import mujoco
import numpy as np


def free_tool_mjcf(model: str, static: str, body: str, tool: str) -> str:
    """A MuJoCo scene of static geoms and a free-floating tool.

    The tool hangs on a free joint, not a mocap body: MuJoCo filters contacts between bodies
    welded to the world, and mocap bodies count as such.

    Parameters
    ----------
    model : str
        The model's name.
    static : str
        The MJCF geoms fixed in the world (the obstacle).
    body : str
        The name of the tool's body.
    tool : str
        The tool's MJCF geoms, in its body's frame (z = the tool axis).
    """
    return (
        f'<mujoco model="{model}"><worldbody>'
        f"{static}"
        f'<body name="{body}"><freejoint/>{tool}</body>'
        "</worldbody></mujoco>"
    )


def axis_quat(axis: np.ndarray) -> np.ndarray:
    """A unit quaternion (w, x, y, z) turning +z onto ``axis`` (the roll about it is free:
    both tools, the clamp's ring and the screwdriver's shaft, are symmetric about their axis)."""
    return axis_quats(np.asarray(axis, float)[None])[0]


def axis_quats(axes: np.ndarray) -> np.ndarray:
    """:func:`axis_quat` of each row of ``axes (n, 3)``, ``(n, 4)``: one array expression,
    since a roadmap checks thousands of poses at once."""
    u = np.asarray(axes, float)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    # z x u = (-u_y, u_x, 0); q = (1 + z.u, z x u), normalised; -z has no such q (its own).
    q = np.column_stack([1.0 + u[:, 2], -u[:, 1], u[:, 0], np.zeros(len(u))])
    flip = u[:, 2] < -1 + 1e-12
    q[flip] = (0.0, 1.0, 0.0, 0.0)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


class FreeToolScene:
    """Collision checks of a free-floating tool's poses (position, axis) against static geoms.

    Parameters
    ----------
    mjcf : str
        The scene (:func:`free_tool_mjcf`): the tool's free joint is its only one.
    """

    def __init__(self, mjcf: str) -> None:
        self.model = mujoco.MjModel.from_xml_string(mjcf)
        self.data = mujoco.MjData(self.model)

    def in_collision(self, positions: np.ndarray, axes: np.ndarray) -> np.ndarray:
        """``(n,)`` bool: does the tool at each pose (body origin, z axis) touch the obstacle?"""
        p = np.atleast_2d(np.asarray(positions, float))
        u = np.atleast_2d(np.asarray(axes, float))
        quats = axis_quats(u)
        out = np.zeros(len(p), dtype=bool)
        for i in range(len(p)):
            self.data.qpos[:3] = p[i]
            self.data.qpos[3:7] = quats[i]
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_collision(self.model, self.data)
            out[i] = self.data.ncon > 0
        return out
