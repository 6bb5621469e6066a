"""Fig. 3: BN-IRL against CBN-IRL trajectories in the semicircle and in a new passage (its
tasks are Fig. 4's: :func:`~cbnirl.analysis.experiments.fig4_left.semicircle_trial`,
:func:`~cbnirl.analysis.experiments.fig4_right.passage_fit` and
:func:`~cbnirl.analysis.experiments.fig4_right.passage_test`).
"""

from __future__ import annotations

from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cbnirl.analysis.methods import PLANE_METHODS  # noqa: E402


def fig3_figure(panels: list[dict[str, Any]]) -> plt.Figure:
    """Fig. 3: rows of (BN-IRL, CBN-IRL) trajectories; each panel a dict with ``world``,
    ``reference`` (T, 2), ``path`` (n, 2), ``subgoals`` (k, 2) and ``title``."""
    from cbnirl.analysis.report.world_plots import draw_trajectory, draw_world

    rows = (len(panels) + 1) // 2
    fig, axes = plt.subplots(rows, 2, figsize=(11, 5.2 * rows), squeeze=False)
    for ax, panel in zip(axes.ravel(), panels, strict=False):
        draw_world(ax, panel["world"])
        ax.plot(*np.asarray(panel["reference"]).T, color="tab:blue", lw=3, alpha=0.35,
                label="demonstration / reference")  # fmt: skip
        method = PLANE_METHODS[panel["method"]]
        draw_trajectory(ax, panel["path"], panel["subgoals"], method.label, method.colour)
        ax.set_title(panel["title"], fontsize=10)
        ax.legend(loc="lower center", fontsize=8)
    fig.tight_layout()
    return fig
