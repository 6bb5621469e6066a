"""The methods the experiments compare, one registry per domain (docs/architecture.md,
"Registries").

- :data:`PLANE_METHODS`: the 2D methods of Fig. 3 and 4 (CBN-IRL, BN-IRL, MaxEnt, Deep MaxEnt),
  each with its trial (:func:`cbnirl.analysis.experiments.fig4_left.semicircle_trial` runs it).
- :data:`ARM_METHODS`: the rows of Table 1 (TO+Human, TO+MaxEnt, TO+BN-IRL, TO+CBN-IRL,
  Dijkstra), each with its planner (:func:`cbnirl.analysis.jobs.arm_plan.plan_initial_poses`
  builds it); the rows with a ``model`` are planned as :data:`LEARNED`, the run's learned task.
- :data:`PEG_METHODS`: the model variants of the screwdriver experiment, with their trial
  (:func:`cbnirl.analysis.experiments.screwdriver.peg_fit`).

Each entry names its function as ``"module:function"``, imported only by :meth:`Method.resolve`,
so importing this module (the CLI does, at start-up) stays light. The labels are the strings the
tables and figures print and the results record; the colours are those of the figures. Adding a
method is one entry here: the CLI's choices, the scripts' defaults, the tables' rows and the
figures' legends all read these registries.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

LEARNED = "learned"  # the arm plan method that replays a run's learned task
PLANE = "cbnirl.analysis.experiments.plane:"
ARM = "cbnirl.analysis.jobs.arm_planners:"
PEG_FIT = "cbnirl.analysis.experiments.screwdriver:peg_fit"


@dataclass(frozen=True)
class Method:
    """One method of an experiment.

    Attributes
    ----------
    name : what the experiments, the sweeps' tasks and the command line call it.
    target : its function, ``"module:function"`` (a trial or a planner; see the registry).
    label : its name in tables and figure legends (and in the results that record it).
    colour : its matplotlib colour in figures.
    """

    name: str
    target: str
    label: str
    colour: str

    def resolve(self) -> Callable[..., Any]:
        """The function :attr:`target` names (its module imported now)."""
        module, _, name = self.target.partition(":")
        return getattr(importlib.import_module(module), name)


@dataclass(frozen=True)
class PlaneMethod(Method):
    """A 2D method: ``target(world, method, eta, seed, sampler) -> dict`` is one trial of it on
    ``world`` (see :func:`cbnirl.analysis.experiments.fig4_left.semicircle_trial`).

    ``model`` is the model variant it fits (:mod:`cbnirl.models.variants`), at an eta; None for a
    baseline, which has no eta.
    """

    model: str | None = None


@dataclass(frozen=True)
class ArmMethod(Method):
    """A row of Table 1: ``target(inputs) -> Planner`` builds its planner
    (:class:`cbnirl.analysis.jobs.arm_planners.PlannerInputs`).

    ``model`` is the model variant Table 1 fits for a learned row (None for the others);
    ``runs`` a regular expression of the fit methods whose runs the row's label names (the whole
    name must match); ``roadmap`` whether it plans on per-pose roadmaps (``n_states`` applies).
    """

    model: str | None = None
    runs: str | None = None
    roadmap: bool = False

    @property
    def plan(self) -> str:
        """The method ``plan_initial_poses`` takes: :data:`LEARNED` for a learned row."""
        return self.name if self.model is None else LEARNED


@dataclass(frozen=True)
class PegMethod(Method):
    """A model variant of the screwdriver experiment (its name is the variant's):
    ``target(method=name, ...)`` fits it; ``linestyle`` draws its replays."""

    linestyle: str = "-"


def _registry(*methods: Method) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for m in methods:
        if m.name in out:
            raise ValueError(f"method {m.name!r} registered twice")
        out[m.name] = m
    return out


PLANE_METHODS: dict[str, PlaneMethod] = _registry(
    PlaneMethod("cbnirl", PLANE + "model_trial", "CBN-IRL", "tab:red", model="cbnirl"),
    PlaneMethod("bnirl", PLANE + "model_trial", "BN-IRL", "tab:blue", model="bnirl"),
    PlaneMethod("maxent", PLANE + "maxent_trial", "MaxEnt", "tab:green"),
    PlaneMethod("deepmaxent", PLANE + "deep_maxent_trial", "Deep MaxEnt", "tab:purple"),
)

# In Table 1's order. Table 1's figure gives each bar (row and eta) a colour of its own; these
# colours are the methods' where one figure draws them together (the 2D ones where they match).
ARM_METHODS: dict[str, ArmMethod] = _registry(
    ArmMethod("human", ARM + "human_planner", "TO+Human", "tab:orange"),
    ArmMethod("maxent", ARM + "maxent_planner", "TO+MaxEnt", "tab:green"),
    ArmMethod("bnirl", ARM + "learned_planner", "TO+BN-IRL", "tab:blue", model="bnirl",
              runs="bnirl", roadmap=True),
    ArmMethod("cbnirl", ARM + "learned_planner", "TO+CBN-IRL", "tab:red",
              model="cbnirl-subsets", runs="cbnirl.*", roadmap=True),
    ArmMethod("dijkstra", ARM + "dijkstra_planner", "Dijkstra", "tab:gray", roadmap=True),
)  # fmt: skip

PEG_METHODS: dict[str, PegMethod] = _registry(
    PegMethod("cbnirl-subsets", PEG_FIT, "cbnirl-subsets", "tab:blue", "-"),
    PegMethod("bnirl", PEG_FIT, "bnirl", "tab:orange", "--"),
)


def plane_method(name: str) -> PlaneMethod:
    """The 2D method called ``name``.

    Raises
    ------
    ValueError
        If none is.
    """
    try:
        return PLANE_METHODS[name]
    except KeyError:
        raise ValueError(f"method: expected one of {tuple(PLANE_METHODS)}, got {name!r}") from None


def plane_models() -> tuple[str, ...]:
    """The 2D methods that fit a model (at an eta), in registry order."""
    return tuple(name for name, m in PLANE_METHODS.items() if m.model is not None)


def arm_models() -> dict[str, str]:
    """Table 1's learned rows: row name -> the model variant it fits."""
    return {name: m.model for name, m in ARM_METHODS.items() if m.model is not None}


def arm_plan_methods() -> tuple[str, ...]:
    """The methods ``plan_initial_poses`` (and ``cbnirl arm plan --method``) takes:
    :data:`LEARNED`, then every row without a model, in Table 1's order."""
    return (LEARNED, *(name for name, m in ARM_METHODS.items() if m.model is None))


def arm_planner(method: str) -> ArmMethod:
    """The entry whose planner plans ``method`` (a plan method, :func:`arm_plan_methods`): the
    row itself, or for :data:`LEARNED` the first learned row (they share the planner).

    Raises
    ------
    ValueError
        If ``method`` is not a plan method.
    """
    rows = [m for m in ARM_METHODS.values() if m.plan == method]
    if not rows:
        raise ValueError(f"method: expected one of {arm_plan_methods()}, got {method!r}")
    return rows[0]


def arm_label(method: str, fit_method: str | None = None) -> str:
    """The Table 1 row name of a plan method; :data:`LEARNED` by the run's model variant
    ``fit_method``: the label of the learned row whose ``runs`` it matches, else ``TO+`` and the
    variant (``TO+learned`` without one)."""
    if method != LEARNED:
        return ARM_METHODS[method].label
    if fit_method is None:
        return f"TO+{LEARNED}"
    for m in ARM_METHODS.values():
        if m.runs is not None and re.fullmatch(m.runs, fit_method):
            return m.label
    return f"TO+{fit_method}"


def peg_method(name: str) -> PegMethod:
    """The screwdriver entry of model variant ``name``; for a variant not registered here, one
    fitted by the same trial, labelled by its name and drawn in black."""
    return PEG_METHODS.get(name) or PegMethod(name, PEG_FIT, name, "k", "-")
