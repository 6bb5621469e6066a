"""Scripted agents for the world environments: follow a trajectory, record an expert demo."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from cbnirl.sim.plane.demos import expert_demo


class WaypointAgent:
    """A policy that follows a trajectory waypoint by waypoint.

    It heads for the current waypoint with a move of at most ``max_step`` and advances once it is
    within ``tol`` of it. With a small ``tol`` the executed path is the waypoint polyline itself,
    so a trajectory that is collision-free is followed without a blocked step; a dense trajectory
    costs one env step per waypoint.

    Parameters
    ----------
    waypoints : (n, 2) array
        The trajectory to follow, e.g. an expert demonstration or a predicted path.
    max_step : float
        The env's ``max_step``: actions are displacements in its units.
    tol : float, optional
        Arrival tolerance, default ``0.05 * max_step``; it absorbs float32 rounding of the
        observation.
    """

    def __init__(self, waypoints: np.ndarray, max_step: float = 2.0, tol: float | None = None):
        self.waypoints = np.asarray(waypoints, dtype=float)
        if self.waypoints.ndim != 2 or self.waypoints.shape[1] != 2 or len(self.waypoints) == 0:
            raise ValueError(f"waypoints must have shape (n, 2), got {self.waypoints.shape}")
        self.max_step = float(max_step)
        self.tol = 0.05 * self.max_step if tol is None else float(tol)
        self.index = 0

    def reset(self) -> None:
        """Start again from the first waypoint."""
        self.index = 0

    @property
    def done(self) -> bool:
        """Whether the last waypoint has been reached."""
        return self.index >= len(self.waypoints)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action ``(2,)`` float32 towards the current waypoint (zero once done)."""
        position = np.asarray(obs[:2], dtype=float)
        while not self.done and np.linalg.norm(self.waypoints[self.index] - position) <= self.tol:
            self.index += 1
        if self.done:
            return np.zeros(2, dtype=np.float32)
        delta = (self.waypoints[self.index] - position) / self.max_step
        length = float(np.linalg.norm(delta))
        # Unit length is a full max_step; the env clips to the disc too, but the action must
        # also lie in the Box(-1, 1) action space.
        if length > 1.0:
            delta /= length
        return np.clip(delta, -1.0, 1.0).astype(np.float32)


def run_agent(
    env: gym.Env, agent: WaypointAgent, seed: int | None = None, max_steps: int | None = None
) -> tuple[np.ndarray, dict[str, Any]]:
    """Run one episode of ``agent`` in ``env``.

    Stops at termination, truncation, after ``max_steps`` (default: the env's registered
    ``max_episode_steps``, else 500), or once the agent has passed its last waypoint.

    Returns
    -------
    positions : (T, 2) array
        The agent's positions (float64), starting with the reset position.
    info : dict
        ``reached_goal`` (bool), ``steps`` (int), ``blocked`` (number of blocked steps),
        ``return`` (summed reward) and ``truncated`` (bool).
    """
    obs, info = env.reset(seed=seed)
    agent.reset()
    return _episode(env, agent, obs, info, max_steps)


def _episode(
    env: gym.Env, agent: WaypointAgent, obs: np.ndarray, info: dict, max_steps: int | None
) -> tuple[np.ndarray, dict[str, Any]]:
    if max_steps is None:
        spec = env.spec
        max_steps = spec.max_episode_steps if spec and spec.max_episode_steps else 500
    positions = [info["position"]]
    steps = blocked = 0
    total = 0.0
    terminated = truncated = False
    while steps < max_steps and not (terminated or truncated):
        action = agent.act(obs)
        if agent.done:
            break
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        blocked += int(info["blocked"])
        total += float(reward)
        if not info["blocked"]:
            positions.append(info["position"])
    summary = {
        "reached_goal": bool(terminated),
        "steps": steps,
        "blocked": blocked,
        "return": total,
        "truncated": bool(truncated),
    }
    return np.asarray(positions), summary


def record_demo(env: gym.Env, seed: int | None = None) -> np.ndarray:
    """Record an expert demonstration ``(T, 2)`` in ``env``.

    Resets ``env`` (drawing a new passage if it randomizes), then follows the world's
    :func:`~cbnirl.sim.plane.demos.expert_demo` with a :class:`WaypointAgent`.

    Raises
    ------
    RuntimeError
        If the expert does not reach the goal.
    """
    # One reset: the expert must follow the world this reset drew, and a second reset of a
    # randomized env would draw another.
    obs, info = env.reset(seed=seed)
    base = env.unwrapped
    agent = WaypointAgent(expert_demo(base.world), base.max_step)
    positions, summary = _episode(env, agent, obs, info, None)
    if not summary["reached_goal"]:
        raise RuntimeError(f"the expert did not reach the goal of {base.world.name!r}: {summary}")
    return positions
