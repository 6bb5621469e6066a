"""Gymnasium environments of the 2D worlds: ``cbnirl/Semicircle-v0`` and ``cbnirl/Passage-v0``.

A point agent moves by bounded displacements; walls block motion with the same rule the roadmap
uses for its edges (:meth:`World.blocked` on the move, :meth:`World.in_collision` on its end).

Observation
    ``Box(4,)`` float32: ``[x, y, goal_x, goal_y]``. The goal is part of the observation because a
    randomized passage moves it on every reset.
Action
    ``Box(-1, 1, (2,))`` float32, a displacement in units of ``max_step``. Its length is clipped to
    ``max_step`` (the disc, keeping its direction), so diagonal actions are no faster.
Reward
    Minus the distance moved, plus ``goal_bonus`` on arriving within ``goal_radius`` of the goal,
    which terminates the episode. Registered with ``max_episode_steps=500`` (truncation).

Importing this module registers both ids; ``gym.make("cbnirl.sim.plane.envs:cbnirl/Passage-v0")``
does the import itself.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from cbnirl.sim.plane.builtins import SINUSOID_RANGES, load_world, sinusoid
from cbnirl.sim.plane.worlds import World

PASSAGE_PARAMS = tuple(SINUSOID_RANGES)  # ("h", "w", "theta0")
MAX_EPISODE_STEPS = 500


def _resolve(world: World | str | Path, overrides: dict[str, float]) -> World:
    world = world if isinstance(world, World) else load_world(world)
    if overrides:
        if not set(PASSAGE_PARAMS) <= set(world.params):
            raise ValueError(f"h, w, theta0 only apply to a sinusoid passage, not {world.name!r}")
        world = sinusoid(**{**{k: world.params[k] for k in PASSAGE_PARAMS}, **overrides})
    return world


class WorldEnv(gym.Env[np.ndarray, np.ndarray]):
    """A point agent in a :class:`~cbnirl.sim.plane.worlds.World` (see the module docstring).

    Parameters
    ----------
    world : World, str or Path
        A world or any spec :func:`~cbnirl.sim.plane.builtins.load_world` accepts.
    h, w, theta0 : float, optional
        Override the parameters of a sinusoid passage ``world``.
    randomize : bool
        Draw a new sinusoid passage (``h, w`` in [0.5, 3], ``theta0`` in [-pi, pi]) from
        ``np_random`` on every reset; ``world`` must be a sinusoid passage.
    max_step : float
        Longest move per step (the roadmap's ``d_max``).
    goal_radius, goal_bonus : float
        Arrival distance and the reward for arriving.
    render_mode : {"rgb_array"}, optional
        ``render()`` then returns an ``(H, W, 3)`` uint8 image.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        world: World | str | Path = "semicircle",
        h: float | None = None,
        w: float | None = None,
        theta0: float | None = None,
        randomize: bool = False,
        max_step: float = 2.0,
        goal_radius: float = 1.0,
        goal_bonus: float = 10.0,
        render_mode: str | None = None,
    ) -> None:
        overrides = {
            k: v for k, v in zip(PASSAGE_PARAMS, (h, w, theta0), strict=True) if v is not None
        }
        self.world = _resolve(world, overrides)
        if randomize and not set(PASSAGE_PARAMS) <= set(self.world.params):
            raise ValueError("randomize=True needs a sinusoid passage world")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        if max_step <= 0 or goal_radius <= 0:
            raise ValueError("max_step and goal_radius must be positive")
        self.randomize = randomize
        self.max_step = float(max_step)
        self.goal_radius = float(goal_radius)
        self.goal_bonus = float(goal_bonus)
        self.render_mode = render_mode
        lo, hi = self.world.bounds[:2].astype(np.float32), self.world.bounds[2:].astype(np.float32)
        # Every sinusoid shares the same bounds, so a randomized passage keeps this space valid.
        self.observation_space = spaces.Box(
            np.concatenate([lo, lo]), np.concatenate([hi, hi]), dtype=np.float32
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.position = self.world.start.astype(float).copy()
        self.path: list[np.ndarray] = [self.position.copy()]
        self._figure: Any = None

    def _obs(self) -> np.ndarray:
        return np.concatenate([self.position, self.world.goal]).astype(np.float32)

    def _info(self, blocked: bool = False, moved: float = 0.0) -> dict[str, Any]:
        return {
            "blocked": blocked,
            "moved": moved,
            "position": self.position.copy(),
            "goal_distance": float(np.linalg.norm(self.world.goal - self.position)),
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options={"start": (x, y)}`` places the agent elsewhere."""
        super().reset(seed=seed)
        if self.randomize:
            draw = {k: float(self.np_random.uniform(*SINUSOID_RANGES[k])) for k in PASSAGE_PARAMS}
            self.world = sinusoid(**draw)
            self._figure = None  # the walls changed
        start = self.world.start if not options or "start" not in options else options["start"]
        start = np.asarray(start, dtype=float).reshape(2)
        if not self.world.in_bounds(start[None])[0] or self.world.in_collision(start[None])[0]:
            raise ValueError(f"start {start.tolist()} is outside the bounds or inside a wall")
        self.position = start.copy()
        self.path = [self.position.copy()]
        return self._obs(), self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Move by ``max_step * action`` unless the move is blocked by a wall."""
        delta = self.max_step * np.asarray(action, dtype=float).reshape(2)
        if not np.all(np.isfinite(delta)):
            raise ValueError(f"action must be finite, got {action}")
        length = float(np.linalg.norm(delta))
        if length > self.max_step:
            delta *= self.max_step / length
        target = np.clip(self.position + delta, self.world.bounds[:2], self.world.bounds[2:])
        blocked = bool(
            self.world.blocked(self.position[None], target[None])[0]
            or self.world.in_collision(target[None])[0]
        )
        moved = 0.0
        if not blocked:
            moved = float(np.linalg.norm(target - self.position))
            self.position = target
            self.path.append(self.position.copy())
        info = self._info(blocked, moved)
        terminated = info["goal_distance"] <= self.goal_radius
        reward = -moved + (self.goal_bonus if terminated else 0.0)
        return self._obs(), reward, terminated, False, info

    def render(self) -> np.ndarray | None:
        """The world, start (green), goal (red), path so far and agent as ``(H, W, 3)`` uint8."""
        if self.render_mode != "rgb_array":
            return None
        if self._figure is None:
            self._figure = self._draw_world()
        fig, path_line, agent = self._figure
        path = np.asarray(self.path)
        path_line.set_data(path[:, 0], path[:, 1])
        agent.set_data([self.position[0]], [self.position[1]])
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()

    def _draw_world(self) -> tuple[Any, Any, Any]:
        # Figure + Agg canvas directly, not pyplot: no global figure state, works headless.
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Circle

        fig = Figure(figsize=(4, 4), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.add_axes((0.02, 0.02, 0.96, 0.96))
        xmin, ymin, xmax, ymax = self.world.bounds
        ax.set_xlim(xmin, xmax)
        ax.set_ylim(ymin, ymax)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        # Line width in points that spans wall_width data units, so the drawn walls are the
        # collision walls.
        points_per_unit = 0.96 * 4 * 72 / max(xmax - xmin, ymax - ymin)
        for wall in self.world.walls:
            ax.plot(*wall.T, color="0.2", lw=self.world.wall_width * points_per_unit)
        ax.add_patch(Circle(tuple(self.world.goal), self.goal_radius, color="tab:red", alpha=0.4))
        ax.plot(*self.world.start, "o", color="tab:green", ms=6)
        ax.plot(*self.world.goal, "*", color="tab:red", ms=10)
        (path_line,) = ax.plot([], [], "-", color="tab:blue", lw=1.2)
        (agent,) = ax.plot([], [], "o", color="tab:blue", ms=6)
        return fig, path_line, agent

    def close(self) -> None:
        """Drop the figure (nothing else holds resources)."""
        self._figure = None


def _register() -> None:
    envs = {
        "cbnirl/Semicircle-v0": {"world": "semicircle"},
        "cbnirl/Passage-v0": {"world": "sinusoid"},
    }
    for env_id, kwargs in envs.items():
        # Re-importing (e.g. pytest's importlib mode) must not re-register and warn.
        if env_id not in gym.registry:
            gym.register(
                env_id,
                entry_point="cbnirl.sim.plane.envs:WorldEnv",
                kwargs=kwargs,
                max_episode_steps=MAX_EPISODE_STEPS,
            )


_register()
