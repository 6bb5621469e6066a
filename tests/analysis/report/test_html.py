"""The posterior report: a self-contained HTML file with the mode, diagnostics and figures."""

from __future__ import annotations

import base64
import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from cbnirl.analysis.diagnostics import DIAGNOSED, diagnose
from cbnirl.analysis.jobs.fit import fit_world
from cbnirl.analysis.report.figures import FIGURES, chain_ranks
from cbnirl.analysis.report.html import (
    LABELS,
    format_ess,
    format_rhat,
    plural,
    print_summary,
    write_report,
)
from cbnirl.analysis.store.run import load_run, metrics_dict, run_tree, save_run
from cbnirl.inference.problem import ProblemConfig
from cbnirl.inference.sampler.fit import FitConfig
from cbnirl.sim.plane.builtins import sinusoid
from cbnirl.sim.plane.roadmap import RoadmapConfig

PROBLEM = ProblemConfig(roadmap=RoadmapConfig(n_states=800, seed=0))


def _fit(**fit):
    return fit_world(sinusoid(), None, PROBLEM, FitConfig(samples=60, warmup=20, **fit), False)


@pytest.fixture(scope="module")
def run():
    return _fit(chains=2)


@pytest.fixture(scope="module")
def report(run, tmp_path_factory) -> tuple[Path, str]:
    tree = run_tree(run)
    path = write_report(run, tree, tmp_path_factory.mktemp("report"))
    return path, path.read_text()


def _table(text: str, cls: str) -> str:
    match = re.search(rf'<table class="{cls}">(.*?)</table>', text, re.S)
    assert match, f"no {cls} table"
    return match.group(1)


def _rows(table: str) -> list[list[str]]:
    rows = re.findall(r"<tr>(.*?)</tr>", table, re.S)
    return [re.findall(r"<td[^>]*>(.*?)</td>", row, re.S) for row in rows[1:]]


def _text(text: str) -> str:
    return re.sub(r"base64,[A-Za-z0-9+/=]+", "base64,", text)


def test_report_is_self_contained_with_every_figure(report) -> None:
    path, text = report
    sources = re.findall(r'<img src="([^"]*)"', text)
    assert len(sources) == len(FIGURES)
    assert all(s.startswith("data:image/png;base64,") for s in sources)
    assert "http" not in _text(text).lower()  # (base64 data may spell it by chance)
    assert "href" not in _text(text).lower() and "<script" not in text.lower()
    for name, src in zip(FIGURES, sources, strict=True):
        assert f'id="fig-{name}"' in text
        png = path.parent / f"{name}.png"
        assert png.read_bytes() == base64.b64decode(src.split(",", 1)[1])
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_shows_mode_and_the_diagnostics_numbers(run, report) -> None:
    _, text = report
    n = len(run.result.mode.partitions)
    assert f"The posterior mode has {n} subgoal" in text
    assert len(_rows(_table(text, "mode"))) == n
    diag = diagnose(run_tree(run))
    rows = {r[0]: r[1:4] for r in _rows(_table(text, "diag"))}
    for name in DIAGNOSED:
        q = diag["quantities"][name]
        want = [format_rhat(q["rhat"]), format_ess(q["ess_bulk"]), format_ess(q["ess_tail"])]
        assert rows[LABELS[name]] == want
    assert "R-hat needs" not in text
    assert "Warning" not in text  # no truncation hits with 10 slots


def test_one_chain_report_says_rhat_needs_two_chains(tmp_path: Path) -> None:
    one = _fit(chains=1)
    text = write_report(one, run_tree(one), tmp_path).read_text()
    assert "R-hat needs at least 2 chains" in text
    table = _table(text, "diag")
    assert "nan" not in table.lower()
    assert all(r[1] == "n/a" for r in _rows(table))


def test_truncation_warning_with_a_tiny_truncation(tmp_path: Path, capsys) -> None:
    tiny = _fit(chains=2, num_slots=1)
    tree = run_tree(tiny)
    assert metrics_dict(tiny, tree)["truncation_hits"] > 0
    text = write_report(tiny, tree, tmp_path).read_text()
    assert 'class="warning"' in text and "larger truncation" in text
    print_summary(tiny, metrics_dict(tiny, tree))
    assert "larger truncation" in " ".join(capsys.readouterr().out.split())


def test_report_after_save_and_load_has_the_same_numbers(run, report, tmp_path: Path) -> None:
    out = save_run(run, tmp_path / "run", report=write_report)
    first = (out / "report.html").read_text()
    assert _text(first) == _text(report[1])
    again, tree = load_run(out)
    second = write_report(again, tree, tmp_path / "again").read_text()
    assert _text(second) == _text(first)
    for cls in ("diag", "mode", "meta"):
        assert _table(second, cls) == _table(first, cls)


def test_text_is_escaped(run, tmp_path: Path) -> None:
    world = dataclasses.replace(run.world, name="<b>w&x</b>")
    odd = dataclasses.replace(run, world=world)
    text = write_report(odd, run_tree(odd), tmp_path).read_text()
    assert "<b>w&x</b>" not in text
    assert "&lt;b&gt;w&amp;x&lt;/b&gt;" in text


def test_print_summary_shows_the_mode(run) -> None:
    console = Console(record=True, width=120)
    print_summary(run, metrics_dict(run, run_tree(run)), console=console)
    out = console.export_text()
    assert f"posterior mode: {plural(len(run.result.mode.partitions), 'subgoal')}" in out
    assert "R-hat" in out and "nan" not in out.lower()


def test_print_summary_prints_to_stdout(run, capsys) -> None:
    print_summary(run, metrics_dict(run, run_tree(run)))
    assert plural(len(run.result.mode.partitions), "subgoal") in capsys.readouterr().out


def test_chain_ranks_are_pooled_with_average_ties() -> None:
    x = np.array([[1.0, 2.0, 2.0], [3.0, 0.0, 5.0]])
    np.testing.assert_array_equal(chain_ranks(x), [[2, 3.5, 3.5], [5, 1, 6]])
