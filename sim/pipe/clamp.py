"""The clamp (a ring the pipe passes through) and its collision check against a pipe in MuJoCo.

The ring lies in the plane normal to its axis: ``CLAMP_SEGMENTS`` capsules on a circle of
``CLAMP_RADIUS`` (tube radius ``CLAMP_TUBE``), so a pipe of radius r passes through it with a
clearance of ``CLAMP_RADIUS - CLAMP_TUBE - r`` (2 cm for the built-in pipes). The pipe is a
chain of capsules along its centre line. :class:`ClampPipeScene` (the one mutable class of this
scene) moves a free-floating clamp to tool poses and reports contacts. :func:`free_tool_mjcf` and
:class:`FreeToolScene` are what it shares with the screwdriver's scene
(:class:`~cbnirl.sim.peg.scene.ShaftBoardScene`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from cbnirl.sim.pipe.tube import Pipe

CLAMP_RADIUS = 0.058
CLAMP_TUBE = 0.008
CLAMP_SEGMENTS = 16


def ring_segments() -> np.ndarray:
    """The ring's capsule end points ``(CLAMP_SEGMENTS, 2, 3)`` in the clamp frame (z = axis)."""
    ang = np.linspace(0.0, 2 * np.pi, CLAMP_SEGMENTS + 1)
    pts = CLAMP_RADIUS * np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=1)
    return np.stack([pts[:-1], pts[1:]], axis=1)


def clamp_geoms(prefix: str = "clamp") -> str:
    """The ring's capsules, in a body whose z axis is the clamp axis."""
    return "".join(
        f'<geom name="{prefix}{i}" type="capsule" size="{CLAMP_TUBE}" contype="1" '
        f'conaffinity="0" fromto="{" ".join(f"{v:.9g}" for v in (*a, *b))}" rgba="0.9 0.5 0.1 1"/>'
        for i, (a, b) in enumerate(ring_segments())
    )


def pipe_geoms(pipe: Pipe) -> str:
    """The pipe as capsules along its centre line (round joints: the bends stay smooth)."""
    line = pipe.centerline
    return "".join(
        f'<geom name="pipe{i}" type="capsule" size="{pipe.radius:.9g}" contype="0" '
        f'conaffinity="1" fromto="{" ".join(f"{v:.9g}" for v in (*a, *b))}" rgba="0.5 0.5 0.55 1"/>'
        for i, (a, b) in enumerate(zip(line[:-1], line[1:], strict=True))
    )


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


def clamp_pipe_mjcf(pipe: Pipe) -> str:
    """A scene with the pipe and a free-floating clamp (:func:`free_tool_mjcf`)."""
    return free_tool_mjcf("clamp_pipe", pipe_geoms(pipe), "clamp", clamp_geoms())


def axis_quat(axis: np.ndarray) -> np.ndarray:
    """A unit quaternion (w, x, y, z) turning +z onto ``axis`` (the roll about it is free:
    the ring is symmetric)."""
    return axis_quats(np.asarray(axis, float)[None])[0]


def axis_quats(axes: np.ndarray) -> np.ndarray:
    """:func:`axis_quat` of each row of ``axes (n, 3)``, ``(n, 4)``: one array expression, as
    a roadmap checks thousands of poses and a per-pose call was 80% of its collision check."""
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


class ClampPipeScene(FreeToolScene):
    """Collision checks of clamp poses (position, axis) against one pipe."""

    def __init__(self, pipe: Pipe) -> None:
        self.pipe = pipe
        super().__init__(clamp_pipe_mjcf(pipe))
