"""Bad user input: every error is an InputError naming the file (or built-in) and the field."""

import copy
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from cbnirl.sim.errors import DemoError, InputError, RoadmapError, WorldError
from cbnirl.sim.plane.builtins import load_world, sinusoid
from cbnirl.sim.plane.demos import load_demo
from cbnirl.sim.plane.roadmap import RoadmapConfig, build_roadmap
from cbnirl.sim.plane.worlds import read_world_file, world_from_dict

NAN, INF = float("nan"), float("inf")

BASE = {
    "type": "walls",
    "bounds": [0.0, 0.0, 20.0, 20.0],
    "walls": [[[10.0, 5.0], [10.0, 15.0]]],
    "start": [2.0, 10.0],
    "goal": [18.0, 10.0],
}


def assert_names(exc: InputError, source: str, field: str, *fragments: str) -> None:
    assert isinstance(exc, InputError)
    assert (exc.source, exc.field) == (source, field)
    message = str(exc)
    assert source in message
    assert f"field '{field}'" in message
    for fragment in fragments:
        assert fragment in message


def write_json(tmp_path: Path, data: object, name: str = "world.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data))  # json writes NaN / Infinity literals, as a user might
    return path


def edit(**changes: object) -> Callable[[dict], None]:
    def apply(data: dict) -> None:
        data.update(changes)

    return apply


def drop(key: str) -> Callable[[dict], None]:
    return lambda data: data.pop(key)


def rename(old: str, new: str) -> Callable[[dict], None]:
    return lambda data: data.update({new: data.pop(old)})


WALL = [[10.0, 5.0], [10.0, 15.0]]
CASES = {
    "missing goal": (drop("goal"), "goal", "missing"),
    "missing walls": (drop("walls"), "walls", "missing"),
    "missing type": (drop("type"), "type", "missing"),
    "typo strat": (rename("start", "strat"), "strat", "did you mean 'start'"),
    "typo wals": (rename("walls", "wals"), "wals", "did you mean 'walls'"),
    "unknown field": (edit(colour="red"), "colour", "known fields"),
    "bad type": (edit(type="maze"), "type", "'maze'"),
    "start not a point": (edit(start="abc"), "start", "[x, y]"),
    "start 3 coordinates": (edit(start=[1.0, 2.0, 3.0]), "start", "[x, y]"),
    "start bool": (edit(start=[True, 2.0]), "start", "number"),
    "goal string coordinate": (edit(goal=["18", 10.0]), "goal", "number"),
    "bounds not a list": (edit(bounds="big"), "bounds", "xmin"),
    "bounds too short": (edit(bounds=[0.0, 0.0, 20.0]), "bounds", "xmin"),
    "bounds x reversed": (edit(bounds=[20.0, 0.0, 0.0, 20.0]), "bounds", "xmin < xmax"),
    "bounds y empty": (edit(bounds=[0.0, 5.0, 20.0, 5.0]), "bounds", "ymin < ymax"),
    "walls not a list": (edit(walls=5), "walls", "polylines"),
    "walls empty": (edit(walls=[]), "walls", "polylines"),
    "wall one point": (edit(walls=[[[1.0, 2.0]]]), "walls[0]", "at least 2"),
    "second wall one point": (edit(walls=[WALL, [[1.0, 2.0]]]), "walls[1]", "at least 2"),
    "wall not points": (edit(walls=[[[1.0, 2.0], "x"]]), "walls[0][1]", "[x, y]"),
    "wall bad coordinate": (edit(walls=[[[1.0, "a"], [2.0, 3.0]]]), "walls[0][0]", "number"),
    "wall repeated point": (edit(walls=[[[1.0, 2.0], [1.0, 2.0]]]), "walls[0]", "differ"),
    "passage one wall": (edit(type="passage"), "walls", "exactly two walls"),
    "passage three walls": (
        edit(type="passage", walls=[WALL, [[1.0, 1.0], [2.0, 1.0]], [[1.0, 19.0], [2.0, 19.0]]]),
        "walls",
        "exactly two walls",
    ),
    "wall_width zero": (edit(wall_width=0.0), "wall_width", "positive"),
    "wall_width string": (edit(wall_width="1"), "wall_width", "number"),
    "NaN start": (edit(start=[NAN, 10.0]), "start", "finite"),
    "NaN goal": (edit(goal=[18.0, NAN]), "goal", "finite"),
    "inf wall": (edit(walls=[[[10.0, 5.0], [INF, 15.0]]]), "walls[0][1]", "finite"),
    "-inf bounds": (edit(bounds=[-INF, 0.0, 20.0, 20.0]), "bounds", "finite"),
    "NaN wall_width": (edit(wall_width=NAN), "wall_width", "finite"),
    "start on wall": (edit(start=[10.0, 10.0]), "start", "inside a wall"),
    "goal in wall thickness": (edit(goal=[10.4, 14.0]), "goal", "inside a wall"),
    "start outside bounds": (edit(start=[-1.0, 10.0]), "start", "outside bounds"),
    "goal outside bounds": (edit(goal=[18.0, 20.5]), "goal", "outside bounds"),
    "start equals goal": (edit(goal=[2.0, 10.0]), "goal", "differ"),
    "waypoint in wall": (edit(waypoints=[[5.0, 5.0], [9.8, 6.0]]), "waypoints[1]", "wall"),
    "demo one point": (edit(demo=[[2.0, 10.0]]), "demo", "at least 2"),
    "demo outside bounds": (edit(demo=[[2.0, 10.0], [30.0, 10.0]]), "demo", "bounds"),
    "NaN demo": (edit(demo=[[2.0, 10.0], [NAN, 10.0]]), "demo[1]", "finite"),
    "params not an object": (edit(params=3), "params", "object"),
    "params not a number": (edit(params={"h": "x"}), "params.h", "number"),
}


@pytest.mark.parametrize("case", CASES)
def test_bad_world_file(case: str, tmp_path: Path) -> None:
    change, field, fragment = CASES[case]
    data = copy.deepcopy(BASE)
    change(data)
    path = write_json(tmp_path, data)
    with pytest.raises(WorldError) as err:
        read_world_file(path)
    assert_names(err.value, str(path), field, fragment)
    with pytest.raises(WorldError):  # the WORLD argument goes through the same loader
        load_world(str(path))


def test_base_world_is_valid(tmp_path: Path) -> None:
    world = read_world_file(write_json(tmp_path, BASE))
    assert world.kind == "walls"


def test_nan_literals_are_written_as_json_accepts_them(tmp_path: Path) -> None:
    data = copy.deepcopy(BASE)
    data["start"] = [NAN, INF]
    path = write_json(tmp_path, data)
    assert "[NaN, Infinity]" in path.read_text()
    with pytest.raises(WorldError) as err:
        read_world_file(path)
    assert_names(err.value, str(path), "start", "nan")


def test_top_level_not_an_object(tmp_path: Path) -> None:
    path = write_json(tmp_path, [BASE])
    with pytest.raises(WorldError) as err:
        read_world_file(path)
    assert_names(err.value, str(path), "<top level>", "object")


def test_dict_source_is_named() -> None:
    data = copy.deepcopy(BASE)
    data["strat"] = data.pop("start")
    with pytest.raises(WorldError) as err:
        world_from_dict(data, "my built-in")
    assert_names(err.value, "my built-in", "strat", "'start'")


@pytest.mark.parametrize(
    "text", ['{"type": "walls", "bounds": [0, 0, 20, 20],', "{'type': 'walls'}", "", "[1, 2,]"]
)
def test_invalid_json(text: str, tmp_path: Path) -> None:
    path = tmp_path / "broken.json"
    path.write_text(text)
    with pytest.raises(WorldError) as err:
        read_world_file(path)
    assert_names(err.value, str(path), "<json>", "invalid JSON at line")


def test_missing_world_file(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.json"
    for load in (read_world_file, load_world):
        with pytest.raises(WorldError) as err:
            load(str(path))
        assert_names(err.value, str(path), "<file>", "no such file")


def test_binary_world_file(tmp_path: Path) -> None:
    path = tmp_path / "binary.json"
    path.write_bytes(b"\xff\xfe\x00\x81 not text")
    with pytest.raises(WorldError) as err:
        read_world_file(path)
    assert_names(err.value, str(path), "<file>")


def test_unknown_world_spec() -> None:
    with pytest.raises(WorldError) as err:
        load_world("semicircel")
    assert_names(err.value, "semicircel", "<world>", "semicircle")


# Demonstration files.

CSV_CASES = {
    "one point": ("x,y\n1,2\n", "<shape>", "at least 2"),
    "no points": ("x,y\n", "<shape>", "at least 2"),
    "three columns": ("x,y,z\n1,2,3\n4,5,6\n", "<shape>", "(T, 2)"),
    "NaN": ("x,y\n1,2\nnan,3\n4,5\n", "row 1", "NaN"),
    "inf": ("x,y\n1,2\n3,4\n5,inf\n", "row 2", "infinite"),
    "bad header": ("a,b\n1,2\n3,4\n", "<header>", "x,y"),
    "no header": ("1,2\n3,4\n5,6\n", "<header>", "x,y"),
    "swapped header": ("y,x\n1,2\n3,4\n", "<header>", "x,y"),
    "empty file": ("", "<header>", "header"),
    "non-numeric cell": ("x,y\n1,2\n3,abc\n", "line 3", "numbers"),
    "short row": ("x,y\n1,2\n3\n4,5\n", "line 3", "2 values"),
}


@pytest.mark.parametrize("case", CSV_CASES)
def test_bad_csv_demo(case: str, tmp_path: Path) -> None:
    text, field, fragment = CSV_CASES[case]
    path = tmp_path / "demo.csv"
    path.write_text(text)
    with pytest.raises(DemoError) as err:
        load_demo(path)
    assert_names(err.value, str(path), field, fragment)


NPY_CASES = {
    "one point": (np.ones((1, 2)), "<shape>", "at least 2"),
    "three columns": (np.ones((5, 3)), "<shape>", "(T, 2)"),
    "flat": (np.ones(6), "<shape>", "(T, 2)"),
    "3-D": (np.ones((4, 2, 1)), "<shape>", "(T, 2)"),
    "NaN": (np.array([[0.0, 1.0], [1.0, 2.0], [2.0, np.nan]]), "row 2", "NaN"),
    "-inf": (np.array([[0.0, -np.inf], [1.0, 2.0]]), "row 0", "infinite"),
    "strings": (np.array([["a", "b"], ["c", "d"]]), "<dtype>", "numbers"),
    "complex": (np.ones((3, 2), dtype=complex), "<dtype>", "numbers"),
}


@pytest.mark.parametrize("case", NPY_CASES)
def test_bad_npy_demo(case: str, tmp_path: Path) -> None:
    array, field, fragment = NPY_CASES[case]
    path = tmp_path / "demo.npy"
    np.save(path, array)
    with pytest.raises(DemoError) as err:
        load_demo(path)
    assert_names(err.value, str(path), field, fragment)


def test_object_npy_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "demo.npy"
    np.save(path, np.array([[1, "a"], [None, 2.0]], dtype=object), allow_pickle=True)
    with pytest.raises(DemoError) as err:
        load_demo(path)
    assert_names(err.value, str(path), "<file>", ".npy")


@pytest.mark.parametrize(("name", "content"), [("demo.npy", b"garbage"), ("demo.csv", b"\xff\xfe")])
def test_unreadable_demo_file(name: str, content: bytes, tmp_path: Path) -> None:
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(DemoError) as err:
        load_demo(path)
    assert_names(err.value, str(path), "<file>")


@pytest.mark.parametrize("name", ["demo.txt", "demo", "demo.json", "demo.CSV.bak"])
def test_unknown_demo_suffix(name: str, tmp_path: Path) -> None:
    path = tmp_path / name
    path.write_text("x,y\n1,2\n3,4\n")
    with pytest.raises(DemoError) as err:
        load_demo(path)
    assert_names(err.value, str(path), "<file>", ".csv or .npy")


def test_missing_demo_file(tmp_path: Path) -> None:
    path = tmp_path / "absent.csv"
    with pytest.raises(DemoError) as err:
        load_demo(path)
    assert_names(err.value, str(path), "<file>", "no such file")


@pytest.mark.parametrize("suffix", [".csv", ".npy"])
def test_demo_outside_world_bounds(suffix: str, tmp_path: Path) -> None:
    world = world_from_dict(BASE)
    demo = np.array([[2.0, 10.0], [5.0, 12.0], [21.0, 10.0], [18.0, 10.0]])
    path = tmp_path / f"demo{suffix}"
    if suffix == ".npy":
        np.save(path, demo)
    else:
        np.savetxt(path, demo, delimiter=",", header="x,y", comments="")
    assert len(load_demo(path)) == 4  # fine without a world
    with pytest.raises(DemoError) as err:
        load_demo(path, world=world)
    assert_names(err.value, str(path), "row 2", "outside bounds")


# Built-in parameters and roadmaps.

SINUSOID_BAD = [
    ({"h": 0.49}, "h"),
    ({"h": 3.01}, "h"),
    ({"w": 0.0}, "w"),
    ({"w": 3.5}, "w"),
    ({"theta0": 3.2}, "theta0"),
    ({"theta0": -3.2}, "theta0"),
    ({"h": NAN}, "h"),
    ({"w": INF}, "w"),
]


@pytest.mark.parametrize(("params", "field"), SINUSOID_BAD)
def test_sinusoid_parameter_out_of_range(params: dict, field: str) -> None:
    with pytest.raises(WorldError) as err:
        sinusoid(**params)
    assert_names(err.value, "sinusoid", field, "expected a number in")


@pytest.mark.parametrize(
    ("spec", "field"),
    [
        ("sinusoid:h=9", "h"),
        ("sinusoid:h=abc", "h"),
        ("sinusoid:q=1", "q"),
        ("sinusoid:h", "h"),
        ("sinusoid:theta0=4", "theta0"),
    ],
)
def test_bad_sinusoid_spec(spec: str, field: str) -> None:
    with pytest.raises(WorldError) as err:
        load_world(spec)
    assert err.value.field == field
    assert f"field '{field}'" in str(err.value)


def test_walled_off_goal_raises_roadmap_error(tmp_path: Path) -> None:
    data = copy.deepcopy(BASE)
    data["walls"] = [[[10.0, 0.0], [10.0, 20.0]]]  # spans the whole height of the bounds
    path = write_json(tmp_path, data, "walled_off.json")
    world = read_world_file(path)
    with pytest.raises(RoadmapError) as err:
        build_roadmap(world, RoadmapConfig(n_states=200, max_rounds=4, seed=0), progress=False)
    assert_names(err.value, str(path), "start/goal", "could not be connected")


def test_walled_off_goal_gives_up_after_max_growth() -> None:
    data = copy.deepcopy(BASE)
    data["walls"] = [[[10.0, 0.0], [10.0, 20.0]]]
    world = world_from_dict(data, "walled_off")
    cfg = RoadmapConfig(n_states=150, max_growth=2.0, max_rounds=10_000, seed=1)
    with pytest.raises(RoadmapError) as err:
        build_roadmap(world, cfg, progress=False)
    assert_names(err.value, "walled_off", "start/goal")
    sampled = int(str(err.value).split("(")[1].split()[0])
    assert 300 <= sampled < 1000  # stops soon after 2 x n_states


BAD_CONFIGS = [
    ({"n_states": 1}, "n_states"),
    ({"k": 0}, "k"),
    ({"d_max": 0.0}, "d_max"),
    ({"sigma": -1.0}, "sigma"),
    ({"uniform_fraction": 1.5}, "uniform_fraction"),
    ({"boundary_fraction": -0.1}, "boundary_fraction"),
    ({"boundary_sigma": 0.0}, "boundary_sigma"),
    ({"keep_collision": 2.0}, "keep_collision"),
    ({"batch": 0}, "batch"),
    ({"max_rounds": 0}, "max_rounds"),
    ({"max_growth": 0.5}, "max_growth"),
    ({"uniform_fraction": 0.6, "boundary_fraction": 0.5}, "uniform_fraction"),
]


@pytest.mark.parametrize(("change", "field"), BAD_CONFIGS)
def test_bad_roadmap_config(change: dict, field: str) -> None:
    world = world_from_dict(BASE)
    with pytest.raises(RoadmapError) as err:
        build_roadmap(world, RoadmapConfig(**{"n_states": 50, **change}), progress=False)
    assert_names(err.value, "roadmap config", field)


def test_error_classes_are_input_errors() -> None:
    for cls in (WorldError, DemoError, RoadmapError):
        assert issubclass(cls, InputError)
        assert issubclass(cls, ValueError)
