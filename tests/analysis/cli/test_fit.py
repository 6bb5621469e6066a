"""``cbnirl fit`` and ``cbnirl report``: the run directory; bad input exits 2, writes nothing."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cbnirl.analysis.cli.main import main

SMALL = [
    "--world",
    "sinusoid",
    "--n-states",
    "900",
    "--samples",
    "60",
    "--warmup",
    "20",
    "--chains",
    "2",
    "--no-progress",
]
RUN_FILES = {"config.json", "posterior.nc", "mode.json", "metrics.json", "report.html"}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fit") / "run"
    assert main(["fit", *SMALL, "--seed", "3", "--out", str(out)]) == 0
    return out


def test_fit_writes_the_run_directory(run_dir: Path) -> None:
    assert RUN_FILES <= {p.name for p in run_dir.iterdir()}
    config = json.loads((run_dir / "config.json").read_text())
    assert config["fit"]["seed"] == 3 and config["fit"]["chains"] == 2
    assert config["provenance"]["versions"]["numpyro"]
    mode = json.loads((run_dir / "mode.json").read_text())
    assert mode["n_subgoals"] == len(mode["partitions"]) >= 1
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["diagnostics"]["chains"] == 2


def test_report_rebuilds_the_same_numbers(run_dir: Path) -> None:
    before = (run_dir / "mode.json").read_text()
    html = (run_dir / "report.html").read_text()
    (run_dir / "report.html").unlink()
    assert main(["report", str(run_dir)]) == 0
    again = (run_dir / "report.html").read_text()
    assert (run_dir / "mode.json").read_text() == before
    strip = lambda text: text.split("<figure")[0]  # noqa: E731 - figures embed PNG bytes
    assert strip(again) == strip(html)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--eta", "0"], "eta"),
        (["--alpha", "-1"], "alpha"),
        (["--chains", "0"], "chains"),
        (["--samples", "0"], "samples"),
        (["--truncation", "0"], "num_slots"),
        (["--method", "nope"], "unknown variant"),
        (["--anneal", "2"], "anneal"),
        (["--split-merge", "-1"], "split_merge"),
        (["--split-merge-replicas", "0"], "split_merge_replicas"),
    ],
)
def test_bad_fit_settings_exit_2(args: list[str], needle: str, tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["fit", *SMALL, *args, "--out", str(out)]) == 2
    assert needle in capsys.readouterr().err
    assert not out.exists()


def test_existing_run_dir_is_refused(run_dir: Path, capsys) -> None:
    before = sorted(p.name for p in run_dir.iterdir())
    assert main(["fit", *SMALL, "--out", str(run_dir)]) == 2
    assert "--force" in capsys.readouterr().err
    assert sorted(p.name for p in run_dir.iterdir()) == before


def test_demo_without_observations_exit_2(tmp_path: Path, capsys) -> None:
    demo = tmp_path / "tiny.csv"
    demo.write_text("x,y\n8,15\n8.01,15.01\n")
    out = tmp_path / "run"
    args = ["fit", "--world", "semicircle", "--demo", str(demo), "--n-states", "2500"]
    assert main([*args, "--no-progress", "--out", str(out)]) == 2
    assert "no observations" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("damage", ["missing", "corrupt", "foreign"])
def test_report_of_a_bad_run_dir_exit_2(damage: str, tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    run.mkdir()
    if damage != "missing":
        (run / "config.json").write_text("{}")
        (run / "posterior.nc").write_bytes(
            b"not a netcdf file" if damage == "corrupt" else _foreign_netcdf(tmp_path)
        )
    assert main(["report", str(run)]) == 2
    err = capsys.readouterr().err
    assert str(run) in err and "Traceback" not in err


def _foreign_netcdf(tmp_path: Path) -> bytes:
    import xarray as xr

    path = tmp_path / "foreign.nc"
    xr.Dataset({"x": ("t", [1.0, 2.0])}).to_netcdf(path, engine="h5netcdf")
    return path.read_bytes()
