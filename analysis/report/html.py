"""The posterior report of a run: a self-contained ``report.html`` (figures embedded, and written
beside it as PNG files) and a terminal summary.

``save_run(run, out, report=write_report)`` writes it into the run directory.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from cbnirl.analysis.diagnostics import DIAGNOSED
from cbnirl.analysis.report.figures import FIGURES
from cbnirl.analysis.store.io import atomic_savefig, atomic_write_text
from cbnirl.analysis.store.run import Run, metrics_dict, mode_dict

RHAT_GOOD = 1.01  # Vehtari et al. (2021)
ESS_PER_CHAIN = 100  # ... and at least 100 effective draws per chain
MISSING = "n/a"
LABELS = {
    "n_subgoals": "number of subgoals",
    "n_partitions": "number of partitions",
    "log_joint": "log joint",
    "obs_subgoal": "subgoal of each observation",
}
CSS = """
body { font-family: sans-serif; max-width: 60rem; margin: 2rem auto; color: #222; }
h1 { font-size: 1.5rem; } h2 { font-size: 1.2rem; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5rem 0 1rem; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.6rem; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
td.bad { background: #fde2e2; }
.warning { background: #fff3cd; border: 1px solid #e0b400; padding: 0.6rem 1rem; }
.note { color: #555; font-size: 0.9rem; }
figure { margin: 1rem 0; } img { max-width: 100%; } figcaption { color: #555; }
"""


def format_rhat(value: float | None) -> str:
    """R-hat as the report shows it."""
    return MISSING if value is None else f"{value:.3f}"


def format_ess(value: float | None) -> str:
    """An effective sample size as the report shows it."""
    return MISSING if value is None else f"{value:.0f}"


def format_number(value: float) -> str:
    """A feature value, tolerance or coordinate as the report shows it."""
    return f"{value:.3g}"


def constraint_text(part: dict[str, Any]) -> str:
    """A mode partition's constraint in words (from
    :func:`~cbnirl.analysis.store.run.mode_dict`)."""
    cons = part["constraint"]
    if cons is None:
        return "no constraint"
    terms = [
        f"|{n} - {format_number(cons['mean'][n])}| <= {format_number(cons['zeta'][n])}"
        for n in cons["features"]
    ]
    return "; ".join(terms)


def position_text(part: dict[str, Any]) -> str:
    """A mode subgoal's position (a tool pose: centre and axis) and roadmap state."""
    pos = part["subgoal_position"]
    if len(pos) == 6:  # tool pose [x, y, z, w u]: show the centre and the unit axis
        u = np.asarray(pos[3:]) / max(float(np.linalg.norm(pos[3:])), 1e-300)
        centre = ", ".join(format_number(v) for v in pos[:3])
        axis = ", ".join(f"{v:.2f}" for v in u)
        return f"centre ({centre}) m, axis ({axis}), state {part['subgoal_state']}"
    coords = ", ".join(format_number(v) for v in pos)
    return f"({coords}), state {part['subgoal_state']}"


def observations_text(part: dict[str, Any]) -> str:
    """Which observations a mode partition holds."""
    obs = part["observations"]
    if not obs:
        return "none"
    span = f"obs {obs[0]} to {obs[-1]}" if len(obs) > 1 else f"obs {obs[0]}"
    return f"{len(obs)} ({span})"


def diagnostic_rows(diag: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per diagnosed quantity: name, formatted R-hat/ESS and whether each is poor."""
    chains = diag["chains"]
    rows = []
    for name in DIAGNOSED:
        q = diag["quantities"][name]
        low = [v is not None and v < ESS_PER_CHAIN * chains for v in (q["ess_bulk"], q["ess_tail"])]
        rows.append(
            {
                "name": name,
                "label": LABELS.get(name, name),
                "rhat": format_rhat(q["rhat"]),
                "ess_bulk": format_ess(q["ess_bulk"]),
                "ess_tail": format_ess(q["ess_tail"]),
                "bad": [q["rhat"] is not None and q["rhat"] > RHAT_GOOD, *low],
                "reduction": q.get("reduction", ""),
            }
        )
    return rows


def truncation_text(run: Run, metrics: dict[str, Any]) -> str | None:
    """The warning when draws fill every slot of the truncation, else ``None``."""
    hits = metrics["truncation_hits"]
    if hits <= 0:
        return None
    k = run.result.config.num_slots
    return (
        f"{100 * hits:.1f}% of the draws use all {k} slots of the truncation "
        f"(n_partitions = num_slots = {k}): the truncation may cut off the posterior. "
        f"Refit with a larger truncation level, e.g. num_slots = {2 * k}."
    )


def anneal_text(run: Run) -> str | None:
    """A note when the draws come from annealed (MAP-search) sampling."""
    t = run.result.config.anneal_final_temperature
    if t is None:
        return None
    return f"Annealed to temperature {t}: the draws are NOT posterior samples."


def kernel_text(run: Run) -> str:
    """The kernel that sampled the run (``fast``, ``generic`` or ``generic+nuts``), and
    ``(auto)`` where ``--kernel auto`` chose it."""
    chosen = " (auto)" if run.result.config.kernel == "auto" else ""
    return f"{run.result.kernel}{chosen}"


def header_rows(run: Run, diag: dict[str, Any]) -> list[tuple[str, str]]:
    """The report's header: what was fitted and how."""
    cfg, prov = run.result.config, run.provenance
    return [
        ("world", run.world.name),
        ("method", cfg.method),
        ("kernel", kernel_text(run)),
        ("eta", f"{cfg.eta:g}"),
        ("alpha", f"{cfg.alpha:g}"),
        ("truncation (num_slots)", str(cfg.num_slots)),
        ("chains x draws", f"{diag['chains']} x {diag['draws']} (warm-up {cfg.warmup})"),
        ("seed", str(cfg.seed)),
        ("observations", str(len(run.problem.obs_states))),
        ("roadmap states", str(len(run.problem.states))),
        ("git commit", str(prov.get("git_commit") or "unknown")),
        ("created", str(prov.get("created") or "unknown")),
    ]


def plural(n: int, word: str) -> str:
    """``"1 subgoal"``, ``"2 subgoals"``."""
    return f"{n} {word}{'' if n == 1 else 's'}"


def mode_sentence(mode: dict[str, Any]) -> str:
    """The posterior mode's headline in words."""
    n = mode["n_subgoals"]
    return (
        f"The posterior mode has {plural(n, 'subgoal')} "
        f"(P(n_subgoals = {n}) = {mode['count_probability']:.3f}; this sequence of subgoals and "
        f"constraints has probability {mode['sequence_probability']:.3f} among those draws)."
    )


# ----------------------------------------------------------------------------- HTML


def _e(text: Any) -> str:
    return html.escape(str(text))


def _table(head: list[str], rows: list[list[str]], cls: str, classes=None) -> str:
    out = [f'<table class="{cls}">', "<tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>"]
    for i, row in enumerate(rows):
        cells = []
        for j, cell in enumerate(row):
            c = classes[i][j] if classes else ""
            cells.append(f'<td class="{c}">{_e(cell)}</td>' if c else f"<td>{_e(cell)}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _header_html(run: Run, diag: dict[str, Any]) -> str:
    rows = [[k, v] for k, v in header_rows(run, diag)]
    return f"<h1>CBN-IRL posterior: {_e(run.world.name)}</h1>\n" + _table(
        ["setting", "value"], rows, "meta"
    )


def _mode_html(mode: dict[str, Any]) -> str:
    rows = [
        [str(j + 1), position_text(p), observations_text(p), constraint_text(p)]
        for j, p in enumerate(mode["partitions"])
    ]
    head = ["partition", "subgoal position", "observations", "constraint"]
    return (
        "<h2>Posterior mode</h2>\n"
        f'<p class="mode-summary">{_e(mode_sentence(mode))}</p>\n'
        + _table(head, rows, "mode")
        + '\n<p class="note">Partitions are ordered by where their subgoal first appears along '
        "the demonstration; a partition's observations need not be contiguous. A constraint "
        "|f - mean| &lt;= zeta keeps the partition inside the band of those feature values.</p>"
    )


def _diagnostics_html(diag: dict[str, Any]) -> str:
    rows, classes = [], []
    for r in diagnostic_rows(diag):
        rows.append([r["label"], r["rhat"], r["ess_bulk"], r["ess_tail"], r["reduction"]])
        classes.append(["", *("num bad" if b else "num" for b in r["bad"]), "note"])
    head = ["quantity", "R-hat", "ESS bulk", "ESS tail", ""]
    notes = [
        f"Label-invariant quantities. Flagged: R-hat &gt; {RHAT_GOOD} or ESS &lt; "
        f"{ESS_PER_CHAIN} per chain. {_e(MISSING)}: undefined (constant draws, or too few chains)."
    ]
    if "note" in diag:
        notes.insert(0, f'<strong class="rhat-note">{_e(diag["note"])}</strong>')
    return (
        "<h2>Diagnostics</h2>\n"
        + _table(head, rows, "diag", classes)
        + "".join(f'\n<p class="note">{n}</p>' for n in notes)
    )


def _figures_html(images: dict[str, bytes]) -> str:
    out = ["<h2>Figures</h2>"]
    for name, data in images.items():
        uri = "data:image/png;base64," + base64.b64encode(data).decode("ascii")
        caption = FIGURES[name][1]
        out.append(
            f'<figure id="fig-{_e(name)}"><img src="{uri}" alt="{_e(caption)}">'
            f"<figcaption>{_e(caption)}</figcaption></figure>"
        )
    return "\n".join(out)


def report_html(run: Run, metrics: dict[str, Any], images: dict[str, bytes]) -> str:
    """The whole report as one HTML document (no external resources)."""
    diag = metrics["diagnostics"]
    warnings = [w for w in (truncation_text(run, metrics), anneal_text(run)) if w]
    body = [
        _header_html(run, diag),
        *(f'<p class="warning"><strong>Warning:</strong> {_e(w)}</p>' for w in warnings),
        _mode_html(mode_dict(run)),
        _diagnostics_html(diag),
        _figures_html(images),
    ]
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>CBN-IRL posterior: {_e(run.world.name)}</title>\n<style>{CSS}</style>\n"
        "</head>\n<body>\n" + "\n".join(body) + "\n</body>\n</html>\n"
    )


def write_figures(run: Run, folder: Path) -> dict[str, bytes]:
    """Each report figure as ``<name>.png`` in ``folder`` (atomically); their bytes, by name."""
    images = {}
    for name, (make, _) in FIGURES.items():
        path = atomic_savefig(folder / f"{name}.png", make(run), dpi=100)
        images[name] = path.read_bytes()
    return images


def write_report(run: Run, tree: xr.DataTree, folder: str | Path) -> Path:
    """Write ``report.html`` (self-contained) and its PNG figures into ``folder``; its path."""
    folder = Path(folder)
    metrics = metrics_dict(run, tree)
    images = write_figures(run, folder)
    return atomic_write_text(folder / "report.html", report_html(run, metrics, images))


# ----------------------------------------------------------------------------- terminal


def print_summary(run: Run, metrics: dict[str, Any], console=None) -> None:
    """The mode, the posterior of the subgoal count and the diagnostics, as rich tables."""
    from rich.console import Console
    from rich.table import Table

    console = console or Console()
    diag, mode = metrics["diagnostics"], mode_dict(run)
    meta = Table(title=f"CBN-IRL posterior: {run.world.name}", show_header=False)
    for key, value in header_rows(run, diag)[:8]:  # up to the seed
        meta.add_row(key, value)
    console.print(meta)
    for warning in (truncation_text(run, metrics), anneal_text(run)):
        if warning:
            console.print(f"[bold yellow]Warning:[/] {warning}", markup=True, highlight=False)
    console.print(mode_sentence(mode), highlight=False)
    parts = Table(title=f"posterior mode: {plural(mode['n_subgoals'], 'subgoal')}")
    for col in ("partition", "subgoal position", "observations", "constraint"):
        parts.add_column(col)
    for j, p in enumerate(mode["partitions"]):
        parts.add_row(str(j + 1), position_text(p), observations_text(p), constraint_text(p))
    console.print(parts)
    counts = Table(title="posterior of the number of subgoals")
    counts.add_column("n_subgoals", justify="right")
    counts.add_column("probability", justify="right")
    for k, prob in mode["count_distribution"].items():
        style = "bold" if int(k) == mode["n_subgoals"] else None
        counts.add_row(k, f"{prob:.3f}", style=style)
    console.print(counts)
    console.print(_diagnostics_table(diag))
    if "note" in diag:
        console.print(diag["note"], style="yellow", highlight=False)


def _diagnostics_table(diag: dict[str, Any]):
    from rich.table import Table

    size = f"{plural(diag['chains'], 'chain')} x {plural(diag['draws'], 'draw')}"
    table = Table(title=f"diagnostics ({size})")
    table.add_column("quantity")
    for col in ("R-hat", "ESS bulk", "ESS tail"):
        table.add_column(col, justify="right")
    for r in diagnostic_rows(diag):
        cells = [
            f"[red]{v}[/]" if bad else v
            for v, bad in zip((r["rhat"], r["ess_bulk"], r["ess_tail"]), r["bad"], strict=True)
        ]
        table.add_row(r["label"], *cells)
    return table
