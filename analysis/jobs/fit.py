"""The main job: world and demonstration in, a fitted :class:`~cbnirl.analysis.store.run.Run`
out."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from cbnirl.analysis.store.provenance import provenance
from cbnirl.analysis.store.run import Run
from cbnirl.inference.problem import ProblemConfig, prepare
from cbnirl.inference.sampler.fit import FitConfig, fit
from cbnirl.inference.tool_problem import prepare_pipe
from cbnirl.models.qtables import precompute_qtables
from cbnirl.models.variants import get_variant
from cbnirl.sim.registry import World
from cbnirl.sim.tool.world import ToolWorld


def fit_world(
    world: World,
    demo_path: np.ndarray | None,
    problem_cfg: ProblemConfig,
    fit_cfg: FitConfig,
    progress: bool = True,
    variant_files: list[dict[str, Any]] | None = None,
) -> Run:
    """Roadmap, projection, Q* tables of the variant's constraint family, then the sampler.

    ``world`` is a 2D world or a tool-pose world (a pipe or pegboard world, a
    :class:`~cbnirl.sim.tool.world.ToolWorld`; ``problem_cfg`` then holds a
    :class:`~cbnirl.sim.tool.roadmap.ToolRoadmapConfig`). The run's config records the kernel
    that ran (``config["kernel"]``; ``config["fit"]["kernel"]`` is the one asked for) and
    ``variant_files``, the plugin files the variants came from
    (:func:`cbnirl.analysis.jobs.plugins.variant_file_records`), where given.
    """
    fit_cfg.validate()
    variant = get_variant(fit_cfg.method)
    prepare_fn = prepare_pipe if isinstance(world, ToolWorld) else prepare
    prep = prepare_fn(world, demo_path, problem_cfg, progress=progress)
    t0 = time.perf_counter()
    qt = precompute_qtables(prep.problem, progress=progress, family=variant.family)
    q_seconds = time.perf_counter() - t0
    result = fit(prep.problem, qt, fit_cfg, progress=progress)
    config = {
        "world": world.to_dict(),
        "problem": prep.config.to_dict(),
        "fit": fit_cfg.to_dict(),
        "kernel": result.kernel,
        "bands": prep.bands,
    }
    if variant_files:
        config["variant_files"] = variant_files
    seconds = {**prep.seconds, "qstar": q_seconds, "sampling": result.seconds}
    return Run(
        world=world,
        problem=prep.problem,
        demo_path=prep.demo.path,
        visited=prep.demo.visited,
        layout=qt.layout,
        masks=qt.masks,
        result=result,
        config=config,
        provenance=provenance(config, fit_cfg.seed),
        seconds=seconds,
    )
