"""Pipes: built-ins and files load, bad pipes are named, the paper's pipe features."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cbnirl.sim.errors import PipeError
from cbnirl.sim.pipe.tube import (
    BEND_RADIUS,
    BUILTIN_PIPES,
    builtin_pipe,
    load_pipe,
    read_pipe_file,
    rounded_polyline,
)
from cbnirl.sim.tool.centerline import centerline_tangents, local_tangents, pipe_features


@pytest.mark.parametrize("name", BUILTIN_PIPES)
def test_builtins_load_and_round_trip_through_a_file(name, tmp_path) -> None:
    pipe = builtin_pipe(name)
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(pipe.to_dict()))
    back = load_pipe(path)
    assert np.array_equal(back.centerline, pipe.centerline) and back.radius == pipe.radius
    steps = np.diff(pipe.centerline, axis=0)
    unit = steps / np.linalg.norm(steps, axis=1, keepdims=True)
    turns = np.degrees(np.arccos(np.clip(np.sum(unit[:-1] * unit[1:], axis=1), -1, 1)))
    assert len(turns) == 0 or turns.max() < 10.0  # bends are rounded, no kinks


def test_fillets_are_tangent_arcs_of_the_given_radius() -> None:
    line = rounded_polyline(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0]], float), 0.2, 9)
    arc = line[1:-1]
    centre = np.array([0.8, 0.2, 0.0])
    assert np.allclose(np.linalg.norm(arc - centre, axis=1), 0.2)
    assert np.allclose(arc[0], [0.8, 0, 0]) and np.allclose(arc[-1], [1, 0.2, 0])


LINE = [[0.4, 0, 0.3], [0.4, 0.1, 0.3]]
BAD = [
    ({"centerline": LINE[:1], "radius": 0.03}, "centerline", "at least 2"),
    ({"centerline": LINE, "radius": 0}, "radius", "positive"),
    ({"centerline": LINE, "radius": -1}, "radius", "positive"),
    ({"centerline": [LINE[0], [1.4, 0.1, 0.3]], "radius": 0.03}, "centerline[1]", "reach"),
    ({"centerline": [[0.4, 0, 0.01], LINE[1]], "radius": 0.03}, "centerline[0]", "table"),
    ({"centerline": [[0.4, 0], [0.4, 0.1]], "radius": 0.03}, "centerline", "[x, y, z]"),
    ({"radius": 0.03}, "centerline", "missing"),
    ({"centerline": LINE, "radius": 0.03, "colour": 1}, "colour", "unknown"),
]


@pytest.mark.parametrize(("data", "field", "needle"), BAD)
def test_bad_pipes_name_the_file_and_field(tmp_path, data, field, needle) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(PipeError) as err:
        read_pipe_file(path)
    assert err.value.field == field and needle in str(err.value) and str(path) in str(err.value)


def test_unknown_names_and_missing_files_are_named() -> None:
    with pytest.raises(PipeError, match="not a built-in pipe"):
        load_pipe("spiral")
    with pytest.raises(PipeError, match="no such file"):
        load_pipe("nowhere.json")


@pytest.mark.parametrize("name", BUILTIN_PIPES)
def test_features_on_the_centre_line(name) -> None:
    pipe = builtin_pipe(name)
    line = pipe.centerline
    tangent = np.diff(line, axis=0)
    mid = 0.5 * (line[:-1] + line[1:])
    start = line[0] + np.array([0.0, -0.2, 0.1])
    f = pipe_features(pipe, mid, tangent, start)
    assert np.all(np.diff(f[:, 0]) > 0) and np.all((f[:, 0] > 0) & (f[:, 0] < 1))  # progress
    assert np.allclose(f[:, 2], 0.0, atol=1e-12)  # centre alignment
    at_points = pipe_features(pipe, line, centerline_tangents(line), start)
    assert np.allclose(at_points[:, 3], 0.0, atol=1e-6)  # along the pipe: no relative angle
    ends = pipe_features(pipe, line[[0, -1]], tangent[[0, -1]], start)
    assert ends[0, 0] == pytest.approx(0.0) and ends[1, 0] == pytest.approx(1.0)
    assert ends[0, 1] == pytest.approx(0.0)  # at the opening: no distance from the pipe
    flipped = pipe_features(pipe, mid, -tangent, start)
    assert np.allclose(flipped, f)  # the ring is symmetric about its axis


def _dense_walk(line: np.ndarray, n: int) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s, line[:, j]) for j in range(3)])


@pytest.mark.parametrize("name", ["bend90", "multibend"])
@pytest.mark.parametrize("offset", [0.0, 0.01])
def test_relative_orientation_is_continuous_round_bends(name, offset) -> None:
    # A fixed axis carried along the line (and 1 cm off it): the angle to the local direction
    # turns with the bend, by about step / bend radius per step, never by a segment's 8 degrees
    # (0.14 rad). Off the line, on a bend's inner side, the nearest point still skips a little
    # from one sample segment to the next (1 cm off: 0.02 rad at most).
    pipe = builtin_pipe(name)
    walk = _dense_walk(pipe.centerline, 4000) + offset * np.array([0.0, 0.0, 1.0])
    step = float(np.linalg.norm(np.diff(walk, axis=0), axis=1).max())
    axis = np.tile(np.array([0.3, 0.2, 1.0]), (len(walk), 1))
    angle = pipe_features(pipe, walk, axis, walk[0])[:, 3]
    jump = 3 * step / BEND_RADIUS + (0.03 if offset else 0.0)
    assert np.abs(np.diff(angle)).max() <= jump
    # Along the line, against the direction it has there.
    inner = _dense_walk(pipe.centerline, 4000)
    ahead = np.diff(inner, axis=0)
    along = pipe_features(pipe, inner[:-1], ahead, inner[0])[:, 3]
    assert along.max() < 0.1  # a chord of the 8-degree samples is within 4 degrees of it


def test_local_tangents_blend_the_points_tangents() -> None:
    line = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    vt = centerline_tangents(line)
    assert np.allclose(vt[1], np.array([1.0, 1.0, 0.0]) / np.sqrt(2))
    got = local_tangents(line, np.array([0, 0, 1]), np.array([0.0, 0.5, 1.0]))
    half = np.array([1.0 + 1 / np.sqrt(2), 1 / np.sqrt(2), 0.0])
    assert np.allclose(got, [vt[0], half / np.linalg.norm(half), vt[2]])


def test_features_off_the_centre_line() -> None:
    pipe = builtin_pipe("straight")  # along +y at x = 0.45, z = 0.25
    start = np.array([0.45, -0.5, 0.25])
    p = np.array([[0.45, 0.0, 0.30], [0.45, -0.3, 0.25]])
    axes = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    f = pipe_features(pipe, p, axes, start)
    assert f[0, 2] == pytest.approx(0.05) and f[0, 3] == pytest.approx(np.pi / 2)
    assert f[0, 0] == pytest.approx(0.5)
    # Before the opening, half-way from the start: d(s, s_pipe) / (d(s_pipe, s0) + d(s, s_pipe)).
    assert f[1, 1] == pytest.approx(0.1 / (0.3 + 0.1)) and f[1, 0] == pytest.approx(0.0)
