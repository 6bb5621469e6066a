"""TO + MaxEnt, the learned-reward baseline of the clamp task (paper Sec. 5, Table 1): the MaxEnt
IRL reward (Ziebart et al. 2008) learned on the training run's 5D tool-pose roadmap, used as a
cost term of the trajectory optimiser, with the goal at the pipe's far end.

Fit. :func:`fit_tool_maxent` runs the linear MaxEnt fit of the 2D baselines
(:func:`cbnirl.inference.baselines.maxent.fit_maxent`, default settings) on what a training run
stores:
its roadmap's neighbour table and state features (the tool features
:data:`~cbnirl.sim.pipe.world.TOOL_FEATURES`, collision included), start, goal and the projected
demonstration (``run.visited``). Nothing needs rebuilding: the run's problem holds the roadmap.
The reward is ``r(f) = w . (f - mean) / scale + bias`` (:class:`ToolReward`).

Plan. :func:`plan_maxent` is TO + Human (:func:`cbnirl.inference.planning.plan_far_end`: one
leg from ``q0`` to the far end, aligned, with clearance from pipe and table, the same number of
waypoints, one initial guess: TrajOpt's straight line in joint space) plus the cost

    - (weight / (L - 1)) * sum_{t=2..L} r(f(q_t))

i.e. ``weight`` times the negative mean reward over the free waypoints, so that ``weight``
means the same whatever L. The reward's constant part (mean, bias) does not change the optimum
and is left out; so is the binary collision feature, which has no gradient (collision is the
optimiser's own clearance constraint). The features of a new world are measured on its pipe and
from its start, as the reward was learned.

Weight. :data:`MAXENT_WEIGHT` = 0.3. The fitted reward is dominated by the relative orientation
(about -10 per radian); the other features weigh less and move by fractions of a unit. At 0.3,
a clamp 0.3 rad off the pipe direction on average costs about 0.9, the order of a leg's
displacement cost (0.2 to 2 rad^2 at L = 8), so the reward shapes the path without the penalty
weights having to outgrow it; larger weights turn the clamp no further and lengthen the path.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np

from cbnirl.inference.baselines.maxent import MaxEntConfig, fit_maxent
from cbnirl.inference.planning import (
    LegSpec,
    PlanConfig,
    TaskPlan,
    plan_specs,
    waypoints,
)
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import ArmScene
from cbnirl.sim.pipe.world import PipeWorld
from cbnirl.sim.sqp.solver import FeatureCost
from cbnirl.sim.tool.centerline import PIPE_FEATURES

MAXENT_WEIGHT = 0.3  # lam: per unit of mean reward over the waypoints (module docstring)
REWARD_FORMAT = "cbnirl-tool-reward/1"


class ToolReward(NamedTuple):
    """A linear MaxEnt reward over standardised tool features.

    ``r(f) = weights . (f - mean) / scale + bias`` for features ``f`` in the order ``names``.
    """

    names: tuple[str, ...]
    weights: np.ndarray  # (K,) over the standardised features
    bias: float  # the per-step reward (constant feature)
    mean: np.ndarray  # (K,) the standardisation: feature means over the roadmap's states ...
    scale: np.ndarray  # (K,) ... and standard deviations

    def reward(self, features: np.ndarray) -> np.ndarray:
        """The reward ``(n,)`` of features ``(n, K)`` (columns in the order of ``names``)."""
        f = np.atleast_2d(np.asarray(features, float))
        if f.shape[1] != len(self.names):
            raise ValueError(f"expected {len(self.names)} feature columns, got {f.shape[1]}")
        return (f - self.mean) / self.scale @ self.weights + self.bias

    def slopes(self, names: tuple[str, ...] = PIPE_FEATURES) -> np.ndarray:
        """``d r / d f`` ``(len(names),)`` per unit of each named feature: ``weights / scale``."""
        idx = [self.names.index(n) for n in names]
        return self.weights[idx] / self.scale[idx]

    def to_dict(self) -> dict[str, Any]:
        """JSON form, read back by :meth:`from_dict`."""
        return {
            "format": REWARD_FORMAT,
            "names": list(self.names),
            "weights": self.weights.tolist(),
            "bias": self.bias,
            "mean": self.mean.tolist(),
            "scale": self.scale.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ToolReward:
        """Read :meth:`to_dict` back (same numbers)."""
        if data.get("format") != REWARD_FORMAT:
            raise ValueError(f"not a tool reward (format {REWARD_FORMAT} expected)")
        names = tuple(data["names"])
        arrays = [np.asarray(data[k], float) for k in ("weights", "mean", "scale")]
        if any(a.shape != (len(names),) for a in arrays):
            raise ValueError(f"weights, mean and scale must hold {len(names)} numbers each")
        return cls(names, arrays[0], float(data["bias"]), arrays[1], arrays[2])


def fit_tool_reward(
    neighbors: np.ndarray,
    features: np.ndarray,
    names: tuple[str, ...],
    start: int,
    goal: int,
    visited: np.ndarray,
    config: MaxEntConfig | None = None,
) -> ToolReward:
    """Linear MaxEnt IRL on a roadmap, as a :class:`ToolReward`.

    Parameters
    ----------
    neighbors : array (S, A) int
        The roadmap's neighbour table.
    features : array (S, K)
        State features, columns named by ``names``.
    names : tuple of str
        The K feature names.
    start, goal : int
        Start and goal states.
    visited : array (N + 1,) int
        The demonstration's state path along roadmap edges.
    config : MaxEntConfig, optional
        Fit settings (default: those of the 2D baselines). The bias must be on and the features
        standardised or not, as the config says.

    Returns
    -------
    ToolReward
    """
    cfg = config or MaxEntConfig()
    if not cfg.bias:
        raise ValueError("the tool reward needs MaxEntConfig(bias=True)")
    if len(names) != np.shape(features)[1]:
        raise ValueError(f"{len(names)} names for {np.shape(features)[1]} feature columns")
    res = fit_maxent(neighbors, features, start, goal, visited, cfg)
    w = res.weights
    return ToolReward(tuple(names), w[:-1], float(w[-1]), res.feature_mean, res.feature_scale)


def fit_tool_maxent(run: Any, config: MaxEntConfig | None = None) -> ToolReward:
    """The MaxEnt reward of a training run (``cbnirl arm fit``): its roadmap, features, start,
    goal and projected demonstration.

    Parameters
    ----------
    run : Run
        A loaded run (:func:`cbnirl.analysis.store.run.load_run`; anything with its ``problem`` and
        ``visited``). Not a directory: loading runs is the analysis layer's, above this one.
    config : MaxEntConfig, optional
        Fit settings (default: those of the 2D baselines, 400 Adam steps).

    Returns
    -------
    ToolReward
    """
    p = run.problem
    names = tuple(p.feature_names)
    return fit_tool_reward(p.neighbors, p.features, names, p.start, p.goal, run.visited, config)


def maxent_cost(reward: ToolReward, weight: float, n_waypoints: int) -> FeatureCost:
    """The SQP cost ``-(weight / (L - 1)) sum_t r(f(q_t))`` of the differentiable features (its
    constant part and the collision feature left out, module docstring)."""
    names = tuple(n for n in PIPE_FEATURES if n in reward.names)
    return FeatureCost(names, -weight / (n_waypoints - 1) * reward.slopes(names))


def plan_maxent(
    world: PipeWorld,
    q0: np.ndarray,
    reward: ToolReward,
    cfg: PlanConfig | None = None,
    scene: ArmScene | None = None,
    kin: ArmKinematics | None = None,
    weight: float = MAXENT_WEIGHT,
) -> TaskPlan:
    """TO + MaxEnt from arm pose ``q0``: one leg to the far end with clearance and the learned
    reward as a cost (module docstring).

    Parameters
    ----------
    world : PipeWorld
        The test world; it must start at the clamp pose of ``q0``.
    q0 : array (6,)
        The start configuration.
    reward : ToolReward
        The learned reward (:func:`fit_tool_maxent`).
    cfg : PlanConfig, optional
        Waypoints, margin, far-end tolerance and SQP settings; the initial guess is TO + Human's
        straight line (``init`` and ``retry`` are not used).
    scene, kin : optional
        The arm scene of the world's pipe and the kinematics (built if not given).
    weight : float
        lam, the weight of the negative mean reward; 0 is TO + Human.

    Returns
    -------
    TaskPlan
        One leg; success as for the other plans (converged, collision free, far end, threaded).
    """
    cfg = cfg or PlanConfig()
    cfg.validate()
    if not (np.isfinite(weight) and weight >= 0):
        raise ValueError(f"weight must be finite and >= 0, got {weight!r}")
    scene = scene or ArmScene(world.pipe)
    kin = kin or ArmKinematics()
    line = replace(cfg, init="line", retry=False)  # TO+Human's one guess (plan_far_end)
    spec = LegSpec("goal", world.goal, (), np.vstack([world.start, world.goal]))
    spec = spec._replace(cost=maxent_cost(reward, weight, waypoints(spec, line)))
    return plan_specs([spec], world, q0, line, scene, kin)
