"""What every paper-reproduction script shares: options from an args dataclass, the sweep
executor options, summaries written atomically with their provenance.

A script declares its paper settings as a frozen dataclass; :func:`parse_args` turns every field
into a command-line option (``--n-states 2500``, tuples take several values, booleans become
``--flag/--no-flag``), so the smoke tests can shrink a run without editing the script.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import sys
import typing
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cbnirl.analysis.errors import SweepError, UsageError
from cbnirl.analysis.jobs.sweep import SweepReport, add_executor_args, executor_kwargs
from cbnirl.analysis.store.io import atomic_write_json, atomic_write_text
from cbnirl.analysis.store.provenance import provenance


@dataclass(frozen=True)
class FitSettings:
    """Roadmap size and sampler settings shared by the scripts (the library defaults, except a
    truncation K = 20, above the subgoal counts the paper reports for its eta grids)."""

    n_states: int = 5000
    chains: int = 4
    warmup: int = 500
    samples: int = 3000
    truncation: int = 20


def fit_kwargs(args: FitSettings) -> dict[str, int]:
    """The :class:`FitSettings` fields of ``args`` as task keyword arguments."""
    return {f.name: getattr(args, f.name) for f in dataclasses.fields(FitSettings)}


def _field_type(tp: Any) -> tuple[Any, bool]:
    """(element type, is a tuple) of a field annotation such as ``tuple[float, ...]``."""
    origin = typing.get_origin(tp)
    if origin is tuple:
        return typing.get_args(tp)[0], True
    if origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
        inner = [a for a in typing.get_args(tp) if a is not type(None)]
        return _field_type(inner[0])
    return tp, False


def parse_args(args_type: type, argv: Sequence[str] | None, description: str):
    """Parse ``argv`` into ``(args_type instance, run_sweep kwargs, show progress)``."""
    hints = typing.get_type_hints(args_type)
    parser = argparse.ArgumentParser(description=description)
    for f in dataclasses.fields(args_type):
        flag = "--" + f.name.replace("_", "-")
        elem, many = _field_type(hints[f.name])
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if elem is bool:
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=default)
            continue
        kind = Path if elem is Path else elem
        parser.add_argument(
            flag,
            type=kind,
            nargs="+" if many else None,
            default=default,
            help=f"(default {default})",
        )
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")
    add_executor_args(parser)
    ns = parser.parse_args(argv)
    values = {}
    for f in dataclasses.fields(args_type):
        v = getattr(ns, f.name)
        values[f.name] = tuple(v) if isinstance(v, list) else v
    try:
        executor = executor_kwargs(ns)
    except (SweepError, UsageError) as exc:  # e.g. --executor ray without the ray extra
        parser.error(str(exc))
    return args_type(**values), executor, not ns.no_progress


def args_dict(args: Any) -> dict[str, Any]:
    """JSON-able form of an args dataclass."""
    out = {}
    for k, v in dataclasses.asdict(args).items():
        out[k] = str(v) if isinstance(v, Path) else list(v) if isinstance(v, tuple) else v
    return out


def write_csv(path: Path, rows: list[dict[str, Any]]) -> Path:
    """Rows (dicts with the same keys) as CSV, atomically."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return atomic_write_text(path, buf.getvalue())


def write_summary(path: Path, args: Any, summary: dict[str, Any], report: SweepReport) -> Path:
    """The summary JSON beside a figure: results, the args, seed, versions and commit."""
    config = args_dict(args)
    return atomic_write_json(
        path,
        {
            "summary": summary,
            "sweep": {
                "done": report.done,
                "skipped": report.skipped,
                "failed": report.failed,
                "seconds": report.seconds,
            },
            "config": config,
            "provenance": provenance(config, int(getattr(args, "seed", 0))),
        },
    )


def stats(values: Sequence[float]) -> dict[str, float]:
    """Mean, standard deviation, median, min and max (NaN-free input)."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return {"mean": float("nan"), "std": float("nan"), "median": float("nan")}
    return {
        "mean": float(v.mean()),
        "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
        "median": float(np.median(v)),
        "min": float(v.min()),
        "max": float(v.max()),
    }


def fail_on(report: SweepReport) -> None:
    """Exit with code 1 and the failures listed if any task failed (the summary is still
    written from the tasks that finished)."""
    if report.failures:
        for f in report.failures:
            print(f"task {f.key} failed: {f.error}", file=sys.stderr)
        sys.exit(1)


def planned_results(planned: Sequence[Any], out_dir: Path) -> dict[str, dict[str, Any]]:
    """``{key: result}`` of the planned tasks only, by key (a sweep folder may also hold tasks
    of other settings)."""
    from cbnirl.analysis.jobs.sweep import collect

    keys = {t.key for t in planned}
    return {r["key"]: r["result"] for r in collect(out_dir) if r["key"] in keys}


def print_rows(rows: list[dict[str, Any]], title: str, columns: Sequence[str]) -> None:
    """The chosen columns of summary rows as a table on the terminal."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    for c in columns:
        table.add_column(c, justify="right")
    for row in rows:
        cells = [row.get(c, "") for c in columns]
        table.add_row(*(f"{v:.3g}" if isinstance(v, float) else str(v) for v in cells))
    Console().print(table)


def publish(
    args: Any, name: str, rows: list[dict[str, Any]], fig: Any, summary: dict, report
) -> None:
    """``<results>/<name>.csv``, ``.png`` and ``.json`` (atomically); exit 1 if tasks failed."""
    import matplotlib.pyplot as plt

    from cbnirl.analysis.store.io import atomic_savefig

    write_csv(args.results / f"{name}.csv", rows)
    atomic_savefig(args.results / f"{name}.png", fig, dpi=120)
    plt.close(fig)
    write_summary(args.results / f"{name}.json", args, summary, report)
    print(f"wrote {args.results / name}.csv, .png and .json")
    fail_on(report)
