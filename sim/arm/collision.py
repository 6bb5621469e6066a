"""Signed distances between the arm scene's geoms and their gradients with respect to the joint
angles, from MuJoCo.

Every pair MuJoCo's collision filters admit is measured (the same pairs
:meth:`~cbnirl.sim.arm.scene.ArmScene.in_collision` checks): the moving geoms (links, clamp ring,
handle) against the environment (pipe capsules, table), and non-adjacent links and the tool
against each other. The scene's model is copied with every geom's margin set to ``cutoff``, so
``mj_collision`` reports each pair closer than ``cutoff``, with its signed distance (negative when
penetrating), the contact normal ``n`` (from geom 1 to geom 2) and the midpoint between the
surfaces; the witness points are ``x1 = pos - dist / 2 n`` on geom 1 and ``x2 = pos + dist / 2 n``
on geom 2. For convex geoms the distance's gradient is ``n^T (J2(x2) - J1(x1))``, with ``Ji`` the
translational Jacobian of the point fixed to geom i's body (from ``mj_jacBody``); static geoms have
``J = 0``.

The copy has MuJoCo's midphase off: its bounding-volume tree is built at compile time without
the margins set here, and culls pairs closer than the margin. With ~25 geoms the midphase saves
nothing anyway.
"""

from __future__ import annotations

import copy
from typing import NamedTuple

import mujoco
import numpy as np

from cbnirl.sim.arm.scene import ArmScene

DEFAULT_CUTOFF = 0.06  # m: pairs farther apart are not reported


class CollisionRows(NamedTuple):
    """The geom pairs closer than the cutoff at one configuration, one row per pair."""

    geom1: np.ndarray  # (n,) int
    geom2: np.ndarray  # (n,) int
    distance: np.ndarray  # (n,) signed distance (m), negative when penetrating
    normal: np.ndarray  # (n, 3) unit, from geom1 to geom2
    point1: np.ndarray  # (n, 3) witness point on geom1
    point2: np.ndarray  # (n, 3) witness point on geom2
    environment: np.ndarray  # (n,) bool: one geom is static (pipe, table)
    gradient: np.ndarray | None  # (n, 6) d distance / d q, or None if not asked for


def _dof_addresses(model: mujoco.MjModel, qpos_adr: np.ndarray) -> np.ndarray:
    """Degree-of-freedom addresses of the hinges at ``qpos_adr`` (same order)."""
    by_qpos = {int(model.jnt_qposadr[j]): int(model.jnt_dofadr[j]) for j in range(model.njnt)}
    return np.array([by_qpos[int(a)] for a in qpos_adr])


class CollisionDistance:
    """Signed distances and their joint-angle gradients for an :class:`ArmScene`.

    Holds its own copy of the scene's MuJoCo model and data (mutated by every query: the one
    mutable class of this module).

    Parameters
    ----------
    scene : ArmScene
        The scene (its model is copied, not changed).
    cutoff : float
        Pairs closer than this (m) are reported.
    """

    def __init__(self, scene: ArmScene, cutoff: float = DEFAULT_CUTOFF) -> None:
        if not cutoff > 0:
            raise ValueError(f"cutoff must be positive, got {cutoff}")
        self.cutoff = float(cutoff)
        self.model = copy.deepcopy(scene.model)
        self.model.geom_margin[:] = self.cutoff
        self.model.geom_gap[:] = 0.0
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_MIDPHASE)
        self.data = mujoco.MjData(self.model)
        self.qpos_adr = scene.qpos_adr
        self.dof_adr = _dof_addresses(self.model, scene.qpos_adr)
        # A geom is static when its body is welded to the world (no joint on its chain).
        self.static = self.model.body_weldid[self.model.geom_bodyid] == 0
        self._jacp = np.zeros((3, self.model.nv))
        self._jacr = np.zeros((3, self.model.nv))

    def geom_name(self, geom: int) -> str:
        """The geom's name (or ``body:geomN`` for an unnamed one)."""
        name = self.model.geom(geom).name
        return name or f"{self.model.body(self.model.geom_bodyid[geom]).name}:geom{geom}"

    def set_q(self, q: np.ndarray, frames: bool = True) -> None:
        """Move the copy to joint angles ``q (6,)``; ``frames``: also the com-based frames
        ``mj_jacBody`` needs (distances alone do not)."""
        self.data.qpos[self.qpos_adr] = np.asarray(q, float).reshape(6)
        mujoco.mj_kinematics(self.model, self.data)
        if frames:
            mujoco.mj_comPos(self.model, self.data)

    def _gradient(
        self, geoms: np.ndarray, p1: np.ndarray, p2: np.ndarray, normal: np.ndarray
    ) -> np.ndarray:
        """``n^T (J2(x2) - J1(x1))`` ``(n, 6)`` for witness points fixed to the geoms' bodies.

        One ``mj_jacBody`` per distinct body; a point's velocity is ``v_o + w x r`` with
        ``r = x - o`` its offset from the body origin, so ``n^T J(x) = n^T Jp_o + (r x n)^T Jr``.
        Static bodies get ``J = 0``.
        """
        bodies = self.model.geom_bodyid[geoms]  # (n, 2)
        jp = np.zeros((self.model.nbody, 3, 6))
        jr = np.zeros((self.model.nbody, 3, 6))
        for body in set(bodies[~self.static[geoms]].tolist()):
            mujoco.mj_jacBody(self.model, self.data, self._jacp, self._jacr, body)
            jp[body], jr[body] = self._jacp[:, self.dof_adr], self._jacr[:, self.dof_adr]
        out = np.zeros((len(geoms), 6))
        for side, point, sign in ((0, p1, -1.0), (1, p2, 1.0)):
            b = bodies[:, side]
            lever = _cross(point - self.data.xpos[b], normal)
            out += sign * (
                np.einsum("ni,nij->nj", normal, jp[b]) + np.einsum("ni,nij->nj", lever, jr[b])
            )
        return out

    def query(self, q: np.ndarray, gradient: bool = True) -> CollisionRows:
        """The pairs closer than the cutoff at ``q``, one row per pair (the closest contact of
        a pair MuJoCo reports twice), sorted by distance.

        Parameters
        ----------
        q : array (6,)
            Joint angles.
        gradient : bool
            Also compute ``d distance / d q`` (one ``mj_jacBody`` per moving body involved).
        """
        rows = self._contacts(q, gradient)
        return self._with_gradient(rows) if gradient else rows

    def critical(
        self, q: np.ndarray, clearance: tuple[float, float], buffer: float, k: int,
        gradient: bool = True,
    ) -> tuple[CollisionRows, np.ndarray]:  # fmt: skip
        """The ``k`` most critical pairs at ``q``: largest ``clearance - distance`` first (a
        pair's closest contact), only those above ``-buffer``; ``clearance`` is (environment
        pairs, self pairs). Returns their rows and ``clearance - distance`` of each: the rows
        of :meth:`query` an SQP keeps, found without building the rest.

        At the SQP's cutoff MuJoCo reports hundreds of contacts (a bent pipe's capsules against
        the ring's), of which the SQP keeps a few pairs, so only those get rows and gradients.
        Ties break as in :meth:`query` (distance, then contact order).
        """
        dist, geoms = self._collide(q, gradient)
        env = self.static[geoms[:, 0]] | self.static[geoms[:, 1]]
        g = np.where(env, clearance[0], clearance[1]) - dist
        pick: list[int] = []
        seen: set[tuple[int, int]] = set()
        for i in np.lexsort((dist, -g)).tolist():  # stable: contact order breaks ties
            if g[i] <= -buffer or len(pick) == k:
                break
            pair = (int(geoms[i, 0]), int(geoms[i, 1]))
            if pair not in seen:  # the first of a pair in this order is its closest
                seen.add(pair)
                pick.append(i)
        idx = np.array(pick, dtype=int)
        rows = self._rows(idx, dist[idx], geoms[idx], env[idx])
        return (self._with_gradient(rows) if gradient else rows), g[idx]

    def linearise(self, q: np.ndarray, rows: CollisionRows) -> CollisionRows:
        """``rows`` (pairs that :meth:`critical` or :meth:`query` found at ``q`` without
        gradients) with their gradients at ``q``: what ``gradient=True`` would have returned,
        without measuring the distances again."""
        self.set_q(q)
        return self._with_gradient(rows)

    def _with_gradient(self, rows: CollisionRows) -> CollisionRows:
        geoms = np.column_stack([rows.geom1, rows.geom2])
        if len(geoms) == 0:
            return rows._replace(gradient=np.zeros((0, 6)))
        return rows._replace(gradient=self._gradient(geoms, rows.point1, rows.point2, rows.normal))

    def _contacts(self, q: np.ndarray, frames: bool) -> CollisionRows:
        """Every pair closer than the cutoff at ``q``, sorted by distance, without gradients
        (``frames``: leave the data ready for them, :meth:`set_q`)."""
        dist, geoms = self._collide(q, frames)
        keep = _closest_per_pair(geoms, dist) if len(dist) else np.zeros(0, dtype=int)
        env = self.static[geoms[keep, 0]] | self.static[geoms[keep, 1]]
        return self._rows(keep, dist[keep], geoms[keep], env)

    def _collide(self, q: np.ndarray, frames: bool) -> tuple[np.ndarray, np.ndarray]:
        """``mj_collision`` at ``q``: every contact's distance ``(n,)`` and geoms ``(n, 2)``."""
        self.set_q(q, frames)
        mujoco.mj_collision(self.model, self.data)
        n = self.data.ncon
        con = self.data.contact
        return np.array(con.dist[:n]), np.array(con.geom[:n]).reshape(n, 2)

    def _rows(self, idx, dist, geoms, env) -> CollisionRows:
        """Rows of contacts ``idx`` of the last ``mj_collision`` (witness points from the
        contact's midpoint and normal), without gradients."""
        con = self.data.contact
        normal = np.array(con.frame[: self.data.ncon]).reshape(-1, 9)[idx, :3]
        pos = np.array(con.pos[: self.data.ncon]).reshape(-1, 3)[idx]
        p1, p2 = pos - 0.5 * dist[:, None] * normal, pos + 0.5 * dist[:, None] * normal
        return CollisionRows(geoms[:, 0], geoms[:, 1], dist, normal, p1, p2, env, None)

    def pair_distance(
        self, q: np.ndarray, geom1: int, geom2: int, distmax: float = 1.0
    ) -> tuple[float, np.ndarray]:
        """Signed distance of one pair at ``q`` by ``mj_geomDistance`` (independent of the
        contact pipeline; ``distmax`` caps it), and the segment ``(2, 3)`` from geom1 to geom2."""
        self.set_q(q)
        fromto = np.zeros(6)
        dist = mujoco.mj_geomDistance(self.model, self.data, geom1, geom2, distmax, fromto)
        return float(dist), fromto.reshape(2, 3)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise ``a x b`` for ``(n, 3)`` arrays (np.cross has a large per-call overhead)."""
    return np.stack(
        [
            a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
        ],
        axis=1,
    )


def _closest_per_pair(geoms: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Indices of the closest contact of each geom pair, by increasing distance."""
    order = np.argsort(dist, kind="stable")
    key = geoms[order, 0] * (int(geoms.max()) + 1) + geoms[order, 1]
    _, first = np.unique(key, return_index=True)
    return order[np.sort(first)]
