"""Fitting on the clamp-passing task: the arm's defaults and the fit ``cbnirl arm fit`` runs.

The command line, Table 1 (:mod:`cbnirl.analysis.experiments.table1`), the screwdriver
experiment and the benchmarks all take the arm's settings from here. Import-light (the CLI
imports it at start-up): the heavy modules are imported when a function needs them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from cbnirl.analysis.errors import UsageError

if TYPE_CHECKING:
    import numpy as np

    from cbnirl.analysis.store.run import Run
    from cbnirl.inference.sampler.fit import FitConfig
    from cbnirl.sim.pipe.world import PipeWorld

ARM_METHOD = "cbnirl-subsets"
ARM_ETA = 0.001  # partition concentration
ARM_TRUNCATION = 10  # most partitions, K
ARM_N_STATES = 5000  # tool-pose roadmap states
MIN_N_STATES = 100  # the smallest roadmap a fit accepts
# Parallel tempering by default on the arm: without it, chains stay in the partition structure
# they start in and disagree on the number of subgoals; with it they agree.
ARM_TEMPERING = "1,0.5,0.25,0.1"
# Rationality of the Boltzmann policy on the arm. Q* = gamma**(h - 1) at h hops from a subgoal,
# so the log-likelihood margin of one hop is alpha (1 - gamma) gamma**(h - 1): with gamma 0.95
# and the straight pipe's demonstration 40 hops long, alpha 100 gives 0.7-1.5 nats over most
# of it, too little to tell which subgoal an action heads for, and partitions then take
# observations from all over the demonstration. Alpha 1000 gives 7-15 nats.
ARM_ALPHA = 1000.0
# Split-merge moves per sweep on the arm (cbnirl.inference.sampler.split_merge). Without them the
# chains of Table 1's eta 1e-3 fit stay in the partitions they start in, even with tempering; one
# move per sweep lets them mix, at about twice the sampling time.
ARM_SPLIT_MERGE = 1


def parse_tempering(text: str) -> tuple[float, ...] | None:
    """``"1,0.5,0.25"`` -> (1.0, 0.5, 0.25); ``"none"`` -> None.

    Raises
    ------
    UsageError
        If ``text`` is neither comma-separated numbers nor ``"none"``.
    """
    if text.strip().lower() in ("none", "off", ""):
        return None
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(
            f"--tempering {text!r}: expected comma-separated numbers or 'none'"
        ) from None


ARM_BETAS = parse_tempering(ARM_TEMPERING)  # (1.0, 0.5, 0.25, 0.1): FitConfig.tempering


def arm_fit_config(
    method: str = ARM_METHOD,
    eta: float = ARM_ETA,
    alpha: float = ARM_ALPHA,
    truncation: int = ARM_TRUNCATION,
    chains: int = 4,
    warmup: int = 500,
    samples: int = 3000,
    seed: int = 0,
    tempering: str = ARM_TEMPERING,
    split_merge: int = ARM_SPLIT_MERGE,
    split_merge_replicas: int | None = None,
    kernel: str = "auto",
) -> FitConfig:
    """The :class:`~cbnirl.inference.sampler.fit.FitConfig` of ``arm fit`` (the arm's defaults,
    tempering included), validated.

    Parameters
    ----------
    method, eta, alpha, truncation, chains, warmup, samples, seed
        As the ``arm fit`` options of the same names.
    tempering : str
        ``"1,0.5,0.25,0.1"`` or ``"none"`` (see :func:`parse_tempering`).
    split_merge : int
        Split-merge moves per sweep (``FitConfig.split_merge``).
    split_merge_replicas : int, optional
        How many of the coldest replicas get them (``FitConfig.split_merge_replicas``; all).
    kernel : str
        ``"auto"``, ``"fast"`` or ``"generic"`` (``FitConfig.kernel``).

    Raises
    ------
    UsageError
        If ``tempering`` is not a list of numbers.
    ModelInputError
        If a field is out of range, or the kernel cannot sample the variant
        (``FitConfig.validate``).
    """
    from cbnirl.inference.sampler.fit import FitConfig

    fit_cfg = FitConfig(
        method=method,
        alpha=alpha,
        eta=eta,
        num_slots=truncation,
        chains=chains,
        warmup=warmup,
        samples=samples,
        seed=seed,
        tempering=parse_tempering(tempering),
        split_merge=split_merge,
        split_merge_replicas=split_merge_replicas,
        kernel=kernel,
    )
    fit_cfg.validate()
    return fit_cfg


def check_n_states(n_states: int) -> None:
    """Raise :class:`~cbnirl.analysis.errors.UsageError` for a roadmap too small to fit on."""
    if n_states < MIN_N_STATES:
        raise UsageError(f"--n-states {n_states}: expected at least {MIN_N_STATES}")


def fit_arm(
    world: PipeWorld,
    demo: np.ndarray | None,
    fit_cfg: FitConfig,
    n_states: int = ARM_N_STATES,
    progress: bool = True,
    variant_files: list[dict] | None = None,
) -> Run:
    """Fit on a pipe world as ``arm fit`` does: a tool-pose roadmap of ``n_states`` seeded by the
    fit's seed, the demonstration (None: the expert's) projected on it, then the sampler.
    ``variant_files`` go to the run's config (:func:`cbnirl.analysis.jobs.fit.fit_world`).

    Returns
    -------
    Run
        The fitted run (not yet saved; see :func:`cbnirl.analysis.store.run.save_run`).

    Raises
    ------
    UsageError
        If ``n_states`` is below 100.
    """
    from cbnirl.analysis.jobs.fit import fit_world
    from cbnirl.inference.tool_problem import arm_problem_config
    from cbnirl.sim.tool.roadmap import ToolRoadmapConfig

    check_n_states(n_states)
    problem_cfg = arm_problem_config(
        roadmap=ToolRoadmapConfig(n_states=n_states, seed=fit_cfg.seed)
    )
    return fit_world(
        world, demo, problem_cfg, fit_cfg, progress=progress, variant_files=variant_files
    )
