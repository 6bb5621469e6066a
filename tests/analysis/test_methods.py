"""The method registries: every entry resolves to a callable and has a label and a colour, the
labels are the strings the tables and figures print, the lookups that replaced the copies give
what those copies gave, and importing the registry stays light."""

from __future__ import annotations

import pytest
from matplotlib.colors import is_color_like

from cbnirl.analysis.methods import (
    ARM_METHODS,
    LEARNED,
    PEG_METHODS,
    PLANE_METHODS,
    arm_label,
    arm_models,
    arm_plan_methods,
    arm_planner,
    peg_method,
    plane_method,
    plane_models,
)

REGISTRIES = {"plane": PLANE_METHODS, "arm": ARM_METHODS, "peg": PEG_METHODS}
ENTRIES = [(domain, name) for domain, reg in REGISTRIES.items() for name in reg]
# The strings the tables and figures print (and the results record): Fig. 3/4's legends,
# Table 1's rows, the screwdriver figure's legends.
PLANE_LABELS = {"cbnirl": "CBN-IRL", "bnirl": "BN-IRL", "maxent": "MaxEnt",
                "deepmaxent": "Deep MaxEnt"}  # fmt: skip
PLANE_COLOURS = {"cbnirl": "tab:red", "bnirl": "tab:blue", "maxent": "tab:green",
                 "deepmaxent": "tab:purple"}  # fmt: skip
ARM_LABELS = {"human": "TO+Human", "maxent": "TO+MaxEnt", "bnirl": "TO+BN-IRL",
              "cbnirl": "TO+CBN-IRL", "dijkstra": "Dijkstra"}  # fmt: skip


@pytest.mark.parametrize(("domain", "name"), ENTRIES)
def test_every_method_resolves_and_has_a_label_and_colour(domain: str, name: str) -> None:
    method = REGISTRIES[domain][name]
    assert method.name == name
    assert callable(method.resolve())
    assert method.label and is_color_like(method.colour)


def test_the_labels_are_the_tables_strings() -> None:
    assert {k: m.label for k, m in PLANE_METHODS.items()} == PLANE_LABELS
    assert {k: m.colour for k, m in PLANE_METHODS.items()} == PLANE_COLOURS
    assert {k: m.label for k, m in ARM_METHODS.items()} == ARM_LABELS
    assert list(ARM_METHODS) == ["human", "maxent", "bnirl", "cbnirl", "dijkstra"]  # Table 1
    styles = {k: (m.label, m.colour, m.linestyle) for k, m in PEG_METHODS.items()}
    assert styles == {"cbnirl-subsets": ("cbnirl-subsets", "tab:blue", "-"),
                      "bnirl": ("bnirl", "tab:orange", "--")}  # fmt: skip


def test_table1_reads_the_registry() -> None:
    from cbnirl.analysis.experiments import table1

    assert table1.ROWS == ("human", "maxent", "bnirl", "cbnirl", "dijkstra")
    assert table1.MODELS == arm_models() == {"bnirl": "bnirl", "cbnirl": "cbnirl-subsets"}
    rows = table1.table_rows({}, [(m, None) for m in table1.ROWS], ("straight",), {})
    assert [r["method"] for r in rows] == list(ARM_LABELS.values())


def test_plan_methods_and_labels() -> None:
    assert arm_plan_methods() == ("learned", "human", "maxent", "dijkstra")
    assert {m: arm_label(m) for m in arm_plan_methods()[1:]} == {
        "human": "TO+Human", "maxent": "TO+MaxEnt", "dijkstra": "Dijkstra"}  # fmt: skip
    # learned: by the run's model variant
    for fit_method, label in [(None, "TO+learned"), ("cbnirl", "TO+CBN-IRL"),
                              ("cbnirl-subsets", "TO+CBN-IRL"), ("cbnirl-py", "TO+CBN-IRL"),
                              ("bnirl", "TO+BN-IRL"), ("bnirl-py", "TO+bnirl-py")]:  # fmt: skip
        assert arm_label(LEARNED, fit_method) == label, fit_method
    assert arm_planner(LEARNED).target.endswith(":learned_planner")
    assert arm_planner("dijkstra").target.endswith(":dijkstra_planner")
    with pytest.raises(ValueError, match="astar"):
        arm_planner("astar")
    # Every learned row plans with one planner: the plan method says which.
    assert {m.target for m in ARM_METHODS.values() if m.plan == LEARNED} == {
        arm_planner(LEARNED).target
    }


def test_plane_lookups() -> None:
    assert plane_models() == ("cbnirl", "bnirl")
    assert all(PLANE_METHODS[m].model == m for m in plane_models())  # the model variant's name
    with pytest.raises(ValueError, match=r"expected one of \('cbnirl', 'bnirl', 'maxent'"):
        plane_method("astar")


def test_a_peg_variant_not_registered_is_drawn_in_black() -> None:
    other = peg_method("cbnirl")
    assert (other.label, other.colour, other.linestyle) == ("cbnirl", "k", "-")
    assert other.target == PEG_METHODS["bnirl"].target  # fitted by the same trial


def test_fig4_legends_are_the_registrys() -> None:
    import matplotlib.pyplot as plt

    from cbnirl.analysis.experiments.fig4_left import fig4_left_figure

    common = {"dtw_total_mean": 10.0, "dtw_total_std": 1.0, "floor_dtw_mean": 5.0}
    rows = [
        {**common, "method": "cbnirl", "eta": 0.1, "subgoals_mean": 3.0, "subgoals_std": 0.0},
        {**common, "method": "maxent", "eta": "", "dtw_total_min": 9.0, "dtw_total_max": 11.0},
    ]
    fig = fig4_left_figure(rows)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    plt.close(fig)
    assert {"CBN-IRL", "MaxEnt (band: min-max)"} <= set(labels)
