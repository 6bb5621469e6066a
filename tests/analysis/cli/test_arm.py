"""``cbnirl arm pipe make | show | fit`` and ``cbnirl predict --pipe``: outputs, the metrics line,
and bad input (pipe files, demonstrations, options) exiting 2 with a message that names it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cbnirl.analysis.cli.main import main
from cbnirl.sim.pipe.demo import expert_tool_demo
from cbnirl.sim.pipe.tube import builtin_pipe
from cbnirl.sim.pipe.world import load_pipe_world
from cbnirl.sim.tool.space import split

TINY = ["--n-states", "2000", "--chains", "1", "--warmup", "20", "--samples", "40",
        "--no-progress"]  # fmt: skip


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("arm") / "run"
    assert main(["arm", "fit", "--pipe", "straight", *TINY, "--out", str(out)]) == 0
    return out


def test_fit_writes_a_run_directory(run_dir: Path) -> None:
    for name in ("config.json", "posterior.nc", "mode.json", "metrics.json", "report.html"):
        assert (run_dir / name).is_file(), name
    config = json.loads((run_dir / "config.json").read_text())
    assert config["world"]["type"] == "pipe"
    assert config["fit"]["method"] == "cbnirl-subsets"
    mode = json.loads((run_dir / "mode.json").read_text())
    assert all(len(p["subgoal_position"]) == 6 for p in mode["partitions"])


def test_predict_on_a_pipe_prints_metrics(run_dir: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "pred.csv"
    code = main(["predict", str(run_dir), "--pipe", "bend90", "--no-progress", "--out", str(out)])
    assert code == 0
    metrics = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("reached_far_end", "collisions", "constraint_violations", "success", "threaded"):
        assert key in metrics
    lines = out.read_text().splitlines()
    assert lines[0] == "x,y,z,ux,uy,uz"
    assert len(lines) == metrics["steps"] + 2
    record = json.loads(out.with_suffix(".json").read_text())
    assert record["config"]["world"]["pipe"]["name"] == "bend90"
    assert "commit" in json.dumps(record["provenance"])


def test_predict_refuses_a_2d_world_for_a_pipe_run(run_dir: Path, tmp_path: Path, capsys):
    out = tmp_path / "p.csv"
    assert main(["predict", str(run_dir), "--world", "semicircle", "--out", str(out)]) == 2
    assert "--pipe" in capsys.readouterr().err
    assert not out.exists()


def test_pipe_make_writes_a_loadable_file(tmp_path: Path) -> None:
    out = tmp_path / "mb.json"
    assert main(["arm", "pipe", "make", "multibend", "--out", str(out)]) == 0
    world = load_pipe_world(str(out))
    np.testing.assert_allclose(world.pipe.centerline, builtin_pipe("multibend").centerline)
    assert main(["arm", "pipe", "make", "multibend", "--out", str(out)]) == 2  # exists


def test_show_renders_a_png(tmp_path: Path) -> None:
    out = tmp_path / "scene.png"
    args = ["arm", "show", "--pipe", "bend180", "--width", "200", "--height", "150"]
    assert main([*args, "--out", str(out)]) == 0
    assert out.stat().st_size > 1000


def _pipe_file(tmp_path: Path, **change) -> Path:
    data = builtin_pipe("straight").to_dict()
    data.update(change)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    return path


BAD_PIPES = {
    "one point": ({"centerline": [[0.45, 0.0, 0.25]]}, "centerline"),
    "zero radius": ({"radius": 0.0}, "radius"),
    "negative radius": ({"radius": -0.01}, "radius"),
    "out of reach": ({"centerline": [[1.2, 0.0, 0.3], [1.4, 0.0, 0.3]]}, "reach"),
    "into the table": ({"centerline": [[0.4, -0.1, 0.01], [0.4, 0.1, 0.01]]}, "table"),
}


@pytest.mark.parametrize("case", sorted(BAD_PIPES))
def test_bad_pipe_exits_2(case: str, tmp_path: Path, capsys) -> None:
    change, word = BAD_PIPES[case]
    path = _pipe_file(tmp_path, **change)
    out = tmp_path / "run"
    assert main(["arm", "fit", "--pipe", str(path), *TINY, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and word in err.lower(), err
    assert not out.exists()


def test_unknown_pipe_name_exits_2(tmp_path: Path, capsys) -> None:
    assert main(["arm", "show", "--pipe", "zigzag", "--out", str(tmp_path / "x.png")]) == 2
    assert "zigzag" in capsys.readouterr().err


@pytest.mark.parametrize("width", [4, 8])
def test_demo_of_the_wrong_width_exits_2(width: int, tmp_path: Path, capsys) -> None:
    demo = tmp_path / "demo.npy"
    np.save(demo, np.zeros((10, width)))
    out = tmp_path / "run"
    assert main(["arm", "fit", "--demo", str(demo), *TINY, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(demo) in err and "T x 5" in err
    assert not out.exists()


def test_fit_from_a_quaternion_demo_file(tmp_path: Path) -> None:
    world = load_pipe_world("straight")
    p, u = split(expert_tool_demo(world), world.weight)
    # Quaternions turning +z onto u (roll free): q = (1 + u_z, -u_y, u_x, 0) normalised.
    q = np.stack([1 + u[:, 2], -u[:, 1], u[:, 0], np.zeros(len(u))], axis=1)
    demo = tmp_path / "demo.csv"
    rows = ["x,y,z,qw,qx,qy,qz"] + [",".join(map(repr, r)) for r in np.hstack([p, q]).tolist()]
    demo.write_text("\n".join(rows) + "\n")
    out = tmp_path / "run"
    assert main(["arm", "fit", "--demo", str(demo), *TINY, "--out", str(out)]) == 0
    assert (out / "mode.json").is_file()
