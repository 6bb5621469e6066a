"""The arm scene in MuJoCo: a table, the UR5e holding the clamp on a handle, and the pipe.

The clamp is mounted on a short handle out of the flange (:data:`CLAMP_MOUNT`): its centre lies
0.16 m along the flange's z axis and the ring axis along the flange's x axis, so a pipe through
the ring runs across the tool axis, beside the wrist instead of into it.

Collision groups (``contype`` / ``conaffinity``): the arm's own geoms collide with everything;
the tool (ring and handle) is ``(1, 0)`` and the environment (table, pipe) ``(0, 1)``, so tool
and environment meet, the arm meets both, and the static table and pipe never meet each other
(MuJoCo skips pairs welded to the world anyway). Adjacent links are excluded explicitly (and by
MuJoCo's parent filter); so is the table against the arm's first moving link, which stands on it.

:class:`ArmScene` is the one mutable class: it moves the arm, reads the clamp site, reports
contacts and renders headless (``MUJOCO_GL=egl`` by default).
"""

from __future__ import annotations

import os

# MuJoCo picks its OpenGL backend when first imported: headless EGL unless the caller chose.
os.environ.setdefault("MUJOCO_GL", "egl")

import importlib
import tempfile
from pathlib import Path

import mujoco
import numpy as np

from cbnirl.sim.arm.ur5e import ur5e_mjcf
from cbnirl.sim.pipe.clamp import CLAMP_RADIUS, CLAMP_TUBE, ring_segments
from cbnirl.sim.pipe.tube import Pipe

CLAMP_OFFSET = 0.16  # clamp centre along the flange z axis (m)
HANDLE_RADIUS = 0.01
# Clamp frame in the flange frame: x_c = y_f, y_c = z_f, z_c (ring axis) = x_f; centre on z_f.
CLAMP_MOUNT = np.array(
    [
        [0.0, 0.0, 1.0, 0.0],
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, CLAMP_OFFSET],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
# Elbow up, tool pointing down (q2 + q3 + q4 = -pi/2), the clamp 0.48 m above the table in
# front of the base: clear of the table and of every built-in pipe.
HOME_Q = np.array([np.pi, -1.6, 1.2, -np.pi / 2 + 0.4, -np.pi / 2, 0.0])
# The table is a solid block under its top and wider than the arm's reach (about 1 m from the
# shoulder), so no link can pass below it: under a thin slab IK and the SQP can put the elbow
# through the table, a configuration no real arm can have.
TABLE_X, TABLE_Y, TABLE_THICKNESS = (-1.1, 1.1), (-1.1, 1.1), 1.1
CAMERA_POS = np.array([1.45, -1.05, 0.95])
CAMERA_TARGET = np.array([0.45, 0.0, 0.25])
CAMERA = "workspace"
CLAMP_SITE = "clamp"
FLANGE_SITE = "flange"
TOOL_GROUP = (1, 0)  # (contype, conaffinity)
ENV_GROUP = (0, 1)
PATH_RADIUS = 0.005
MAX_IMAGE = (1920, 1080)  # offscreen buffer (width, height): the largest render() accepts

_TOOL_RGBA = (0.9, 0.5, 0.1, 1.0)
_PIPE_RGBA = (0.5, 0.5, 0.55, 1.0)
_TABLE_RGBA = (0.75, 0.68, 0.55, 1.0)
_PATH_RGBA = np.array([0.1, 0.7, 0.2, 1.0], dtype=np.float32)


def _mat_quat(mat: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(mat, dtype=float).reshape(9))
    return quat


def _quat_mat(quat: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, float))
    return mat.reshape(3, 3)


def _load_arm(arm_xml: str | Path | None) -> tuple[mujoco.MjSpec, str]:
    if arm_xml is None:
        return mujoco.MjSpec.from_string(ur5e_mjcf()), "<ur5e_mjcf>"
    path = Path(arm_xml)
    if not path.is_file():
        raise ValueError(f"{path}: no such arm MJCF file")
    return mujoco.MjSpec.from_file(str(path)), str(path)  # from_file rejects a Path


def _flange(spec: mujoco.MjSpec, source: str) -> tuple[mujoco.MjsBody, np.ndarray]:
    """The body holding the flange site, and the site's pose (4, 4) in that body's frame."""
    site = spec.site(FLANGE_SITE)
    if site is None:
        raise ValueError(f"{source}: the arm has no site named {FLANGE_SITE!r} (the flange frame)")
    # Compile to read the pose: the file may give it as euler or axisangle, in degrees.
    compiled = spec.compile().site(FLANGE_SITE)
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = _quat_mat(compiled.quat), compiled.pos
    return site.parent, pose


def _add_clamp(body: mujoco.MjsBody, flange_pose: np.ndarray) -> None:
    """Ring, handle and the ``clamp`` site, in a body welded to the flange's body."""
    mount = flange_pose @ CLAMP_MOUNT
    clamp = body.add_body(name="clamp", pos=mount[:3, 3], quat=_mat_quat(mount[:3, :3]))
    contype, conaffinity = TOOL_GROUP
    for i, (a, b) in enumerate(ring_segments()):
        clamp.add_geom(
            name=f"clamp{i}",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[CLAMP_TUBE, 0, 0],
            fromto=[*a, *b],
            contype=contype,
            conaffinity=conaffinity,
            rgba=_TOOL_RGBA,
        )
    # From the flange origin to the ring's near edge (the side facing the flange, -y_c).
    flange_in_clamp = -CLAMP_MOUNT[:3, :3].T @ CLAMP_MOUNT[:3, 3]
    clamp.add_geom(
        name="handle",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        size=[HANDLE_RADIUS, 0, 0],
        fromto=[*flange_in_clamp, 0.0, -CLAMP_RADIUS, 0.0],
        contype=contype,
        conaffinity=conaffinity,
        rgba=_TOOL_RGBA,
    )
    clamp.add_site(name=CLAMP_SITE, size=[0.01, 0, 0])


def _add_table(world: mujoco.MjsBody) -> None:
    (x0, x1), (y0, y1) = TABLE_X, TABLE_Y
    table = world.add_body(name="table")
    table.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[(x1 - x0) / 2, (y1 - y0) / 2, TABLE_THICKNESS / 2],
        pos=[(x0 + x1) / 2, (y0 + y1) / 2, -TABLE_THICKNESS / 2],  # top face at z = 0
        contype=ENV_GROUP[0],
        conaffinity=ENV_GROUP[1],
        rgba=_TABLE_RGBA,
    )


def _add_pipe(world: mujoco.MjsBody, pipe: Pipe) -> None:
    line = pipe.centerline
    for i, (a, b) in enumerate(zip(line[:-1], line[1:], strict=True)):
        world.add_geom(
            name=f"pipe{i}",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[pipe.radius, 0, 0],
            fromto=[*a, *b],
            contype=ENV_GROUP[0],
            conaffinity=ENV_GROUP[1],
            rgba=_PIPE_RGBA,
        )


def _look_at_quat(pos: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera orientation looking from ``pos`` at ``target`` (MuJoCo cameras look along -z)."""
    forward = (target - pos) / np.linalg.norm(target - pos)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return _mat_quat(np.stack([right, up, -forward], axis=1))


def _add_light_camera(world: mujoco.MjsBody) -> None:
    world.add_light(
        name="key", pos=[0.6, -0.6, 2.0], dir=[-0.1, 0.3, -1.0], diffuse=[0.8, 0.8, 0.8]
    )
    world.add_camera(
        name=CAMERA, pos=CAMERA_POS, quat=_look_at_quat(CAMERA_POS, CAMERA_TARGET), fovy=50
    )


def _chain_bodies(spec: mujoco.MjSpec, tip: mujoco.MjsBody) -> list[mujoco.MjsBody]:
    """Bodies from the world's child down to ``tip`` (the flange's body)."""
    chain = []
    body = tip
    while body.name != spec.worldbody.name:
        chain.append(body)
        body = body.parent
    return chain[::-1]


def _add_excludes(spec: mujoco.MjSpec, tip: mujoco.MjsBody) -> None:
    """Adjacent links never count; nor does the table against the first moving link."""
    chain = _chain_bodies(spec, tip)
    # Excludes name bodies: an unnamed one (possible in another arm's file) keeps MuJoCo's
    # parent filter only.
    for parent, child in zip(chain[:-1], chain[1:], strict=True):
        if parent.name and child.name:
            spec.add_exclude(bodyname1=parent.name, bodyname2=child.name)
    moving = [body for body in chain if body.first_joint() is not None]
    if moving and moving[0].name:
        spec.add_exclude(bodyname1="table", bodyname2=moving[0].name)


def arm_scene_spec(pipe: Pipe | None = None, arm_xml: str | Path | None = None) -> mujoco.MjSpec:
    """The scene as an :class:`mujoco.MjSpec`: table, arm with clamp, pipe, light and camera.

    Parameters
    ----------
    pipe : Pipe, optional
        The pipe, as a chain of capsules (none if not given).
    arm_xml : str or Path, optional
        An MJCF file of a UR5e with a site named ``flange`` (default: the DH model of
        :func:`~cbnirl.sim.arm.ur5e.ur5e_bodies`).

    Raises
    ------
    ValueError
        Naming the file, if it does not exist or has no ``flange`` site.
    """
    spec, source = _load_arm(arm_xml)
    spec.modelname = "arm_scene"
    body, flange_pose = _flange(spec, source)
    _add_clamp(body, flange_pose)
    _add_table(spec.worldbody)
    if pipe is not None:
        _add_pipe(spec.worldbody, pipe)
    _add_light_camera(spec.worldbody)
    _add_excludes(spec, body)
    spec.visual.global_.offwidth, spec.visual.global_.offheight = MAX_IMAGE
    return spec


def arm_scene_mjcf(pipe: Pipe | None = None, arm_xml: str | Path | None = None) -> str:
    """The scene of :func:`arm_scene_spec` as MJCF text."""
    spec = arm_scene_spec(pipe, arm_xml)
    spec.compile()  # to_xml needs a compiled spec
    return spec.to_xml()


def _arm_qpos(model: mujoco.MjModel, tip: int) -> np.ndarray:
    """qpos addresses of the hinges from the base to body ``tip``, base first."""
    adr = []
    body = tip
    while body > 0:
        first, count = model.body_jntadr[body], model.body_jntnum[body]
        adr = [model.jnt_qposadr[j] for j in range(first, first + count)] + adr
        body = model.body_parentid[body]
    if len(adr) != 6:
        raise ValueError(f"expected 6 joints from the base to the flange, found {len(adr)}")
    return np.asarray(adr)


def _use_requested_gl() -> None:
    """Honour MUJOCO_GL even if mujoco was imported before this module set it (it reads the
    variable on import and would otherwise try GLFW, which needs a display)."""
    from mujoco.rendering.classic import gl_context

    wanted = os.environ.get("MUJOCO_GL", "").lower()
    backends = {"egl": "mujoco.egl", "osmesa": "mujoco.osmesa"}
    if wanted in backends and getattr(gl_context, "_MUJOCO_GL", wanted) != wanted:
        gl_context.GLContext = importlib.import_module(backends[wanted]).GLContext
        gl_context._MUJOCO_GL = wanted


def _draw_path(scene: mujoco.MjvScene, points: np.ndarray) -> None:
    """Small spheres at ``points (n, 3)`` joined by thin capsules, as user geoms."""
    points = np.asarray(points, float).reshape(-1, 3)
    needed = 2 * len(points) - 1
    if scene.ngeom + needed > scene.maxgeom:
        raise ValueError(f"{len(points)} path points do not fit the scene's {scene.maxgeom} geoms")
    eye, size = np.eye(3).reshape(9), np.array([PATH_RADIUS, 0.0, 0.0])
    for i, point in enumerate(points):
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_SPHERE, size, point, eye, _PATH_RGBA)
        scene.ngeom += 1
        if i == 0:
            continue
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, size, point, eye, _PATH_RGBA)
        mujoco.mjv_connector(
            geom, mujoco.mjtGeom.mjGEOM_CAPSULE, PATH_RADIUS / 2, points[i - 1], point
        )
        scene.ngeom += 1


class ArmScene:
    """The UR5e with the clamp, the table and optionally a pipe: clamp poses, contacts, images.

    Parameters
    ----------
    pipe : Pipe, optional
        The pipe in the scene.
    arm_xml : str or Path, optional
        Another UR5e MJCF with a ``flange`` site (see :func:`arm_scene_spec`).
    """

    def __init__(self, pipe: Pipe | None = None, arm_xml: str | Path | None = None) -> None:
        self.pipe = pipe
        self.model = arm_scene_spec(pipe, arm_xml).compile()
        self.data = mujoco.MjData(self.model)
        self.qpos_adr = _arm_qpos(self.model, self.model.site(FLANGE_SITE).bodyid[0])
        self._clamp = self.model.site(CLAMP_SITE).id
        self._renderer: mujoco.Renderer | None = None

    def set_q(self, q: np.ndarray) -> None:
        """Move the arm to joint angles ``q (6,)`` (kinematics only: no dynamics)."""
        self.data.qpos[self.qpos_adr] = np.asarray(q, float).reshape(6)
        mujoco.mj_kinematics(self.model, self.data)

    def clamp_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The clamp's centre ``(3,)`` and ring axis ``(3,)`` at ``q``, from the ``clamp`` site."""
        self.set_q(q)
        xmat = self.data.site_xmat[self._clamp].reshape(3, 3)
        return self.data.site_xpos[self._clamp].copy(), xmat[:, 2].copy()

    def _geom_name(self, geom: int) -> str:
        name = self.model.geom(geom).name
        return name or f"{self.model.body(self.model.geom_bodyid[geom]).name}:geom{geom}"

    def collisions(self, q: np.ndarray) -> list[tuple[str, str, float]]:
        """Penetrating contacts at ``q``: ``(geom1, geom2, distance <= 0)`` (arm or clamp
        against pipe or table, and non-adjacent links against each other)."""
        self.set_q(q)
        mujoco.mj_collision(self.model, self.data)
        return [
            (self._geom_name(c.geom1), self._geom_name(c.geom2), float(c.dist))
            for c in self.data.contact[: self.data.ncon]
            if c.dist <= 0.0
        ]

    def in_collision(self, q: np.ndarray) -> bool:
        """Does anything touch at ``q`` (see :meth:`collisions`)?"""
        return bool(self.collisions(q))

    def _renderer_for(self, width: int, height: int) -> mujoco.Renderer:
        if self._renderer is not None and (self._renderer.width, self._renderer.height) != (
            width,
            height,
        ):
            self._renderer.close()
            self._renderer = None
        if self._renderer is None:
            _use_requested_gl()
            self._renderer = mujoco.Renderer(self.model, height=height, width=width)
        return self._renderer

    def render(
        self,
        q: np.ndarray,
        width: int = 640,
        height: int = 480,
        path_points: np.ndarray | None = None,
    ) -> np.ndarray:
        """An image ``(height, width, 3) uint8`` of the scene at ``q`` from the workspace camera.

        Parameters
        ----------
        q : array (6,)
            Joint angles.
        width, height : int
            Image size, at most :data:`MAX_IMAGE`.
        path_points : array (n, 3), optional
            A path drawn as small spheres joined by segments (e.g. the clamp's path).
        """
        self.set_q(q)
        mujoco.mj_camlight(self.model, self.data)  # mj_kinematics leaves cameras and lights
        renderer = self._renderer_for(width, height)
        renderer.update_scene(self.data, camera=CAMERA)
        if path_points is not None:
            _draw_path(renderer.scene, path_points)
        return renderer.render().copy()

    def close(self) -> None:
        """Free the renderer's OpenGL context (a later :meth:`render` makes a new one)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def save_png(image: np.ndarray, path: str | Path) -> Path:
    """Write ``image (H, W, 3) uint8`` as a PNG, atomically (a temporary file in the same
    folder, then renamed: a reader never sees half a file).

    Returns
    -------
    Path
        The written file.
    """
    import matplotlib.image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        matplotlib.image.imsave(tmp, np.asarray(image), format="png")  # what plt.imsave calls
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
