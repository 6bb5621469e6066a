"""Expert demonstrations: built-in experts, the passage reference path, and user demo files."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from cbnirl.sim.errors import DemoError
from cbnirl.sim.geometry import resample_path
from cbnirl.sim.plane.worlds import World

DEMO_POINTS = 181


def _ratio_and_gradient(world: World, p: np.ndarray) -> tuple[float, np.ndarray]:
    """g(p) = d_left - d_right and its gradient (difference of unit vectors away from each wall)."""
    grads, dists = [], []
    for j in (0, 1):
        d, near = world.wall_nearest(p[None], j)
        dists.append(d[0])
        grads.append((p - near[0]) / max(d[0], 1e-12))
    return dists[0] - dists[1], grads[0] - grads[1]


def passage_reference(world: World, step: float = 0.1, n_points: int = DEMO_POINTS) -> np.ndarray:
    """The path from start to goal that keeps the wall distance ratio at 0.5 (equal clearance).

    Marches along the level set d_left = d_right: a step along its tangent, then Newton steps back
    onto it. No library traces the medial axis of two polylines; this is a few lines of geometry.

    Returns
    -------
    (n_points, 2) array, evenly spaced by arc length, from ``world.start`` to ``world.goal``.
    """
    if world.kind != "passage":
        raise DemoError(world.source, "type", "a reference path needs a 'passage' world")
    p = world.start.astype(float).copy()
    heading = world.goal - world.start
    heading /= np.linalg.norm(heading)
    path = [p.copy()]
    max_steps = int(10 * np.sum(world.bounds[2:] - world.bounds[:2]) / step)
    for _ in range(max_steps):
        if np.linalg.norm(world.goal - p) <= step:
            break
        _, grad = _ratio_and_gradient(world, p)
        tangent = np.array([-grad[1], grad[0]])
        norm = np.linalg.norm(tangent)
        tangent = heading if norm < 1e-9 else tangent / norm
        if tangent @ heading < 0:
            tangent = -tangent
        q = p + step * tangent
        for _ in range(3):
            g, grad = _ratio_and_gradient(world, q)
            q = q - g * grad / max(grad @ grad, 1e-12)
        heading = (q - p) / max(np.linalg.norm(q - p), 1e-12)
        p = q
        path.append(p.copy())
    else:
        raise DemoError(world.source, "walls", "the equal-clearance path never reached the goal")
    path.append(world.goal.astype(float))
    return resample_path(np.asarray(path), n_points)


def expert_demo(world: World) -> np.ndarray:
    """The built-in expert demonstration of a world, ``(T, 2)``.

    A world file's embedded ``demo`` wins (the semicircle ships its arc at constant distance from
    the wall this way); a passage's expert is its equal-clearance reference path.
    """
    if world.demo is not None:
        return world.demo
    if world.kind == "passage":
        return passage_reference(world)
    raise DemoError(
        world.source,
        "demo",
        "a 'walls' world has no built-in expert: embed a 'demo' in the world file "
        "or pass --demo FILE",
    )


def reference_path(world: World) -> np.ndarray | None:
    """The path a world's results are scored against: the embedded demo or the passage reference."""
    if world.demo is not None:
        return world.demo
    if world.kind == "passage":
        return passage_reference(world)
    return None


def _read_csv(path: Path) -> np.ndarray:
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise DemoError(str(path), "<header>", "empty file; expected a header such as x,y")
    header = [h.strip() for h in rows[0]]
    if not header or header[0] != "x" or (len(header) > 1 and header[1] != "y"):
        raise DemoError(str(path), "<header>", f"expected a header x,y[,z,...], got {rows[0]}")
    data = []
    for line, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) != len(header):
            raise DemoError(
                str(path), f"line {line}", f"expected {len(header)} values, got {len(row)}"
            )
        try:
            data.append([float(v) for v in row])
        except ValueError:
            raise DemoError(str(path), f"line {line}", f"expected numbers, got {row}") from None
    return np.asarray(data, dtype=float).reshape(-1, len(header))


def read_demo_array(path: str | Path) -> np.ndarray:
    """The numbers of a demonstration file: CSV (header ``x,y[,...]``) or ``.npy``, as floats.

    Raises
    ------
    DemoError
        If the file is missing, unreadable, not numeric, or holds NaN or infinite values.
    """
    path = Path(path)
    source = str(path)
    if not path.is_file():
        raise DemoError(source, "<file>", "no such file")
    if path.suffix == ".npy":
        try:
            demo = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise DemoError(source, "<file>", f"not a readable .npy array: {exc}") from None
        if demo.dtype.kind not in "iuf":
            raise DemoError(source, "<dtype>", f"expected numbers, got dtype {demo.dtype}")
        demo = demo.astype(float)
    elif path.suffix == ".csv":
        try:
            demo = _read_csv(path)
        except UnicodeDecodeError:
            raise DemoError(source, "<file>", "not a UTF-8 text file") from None
    else:
        raise DemoError(source, "<file>", "expected a .csv or .npy file")
    if demo.ndim == 2:
        bad = ~np.isfinite(demo).all(axis=1)
        if bad.any():
            raise DemoError(source, f"row {int(np.argmax(bad))}", "NaN or infinite value")
    return demo


def load_demo(path: str | Path, dim: int = 2, world: World | None = None) -> np.ndarray:
    """Read a demonstration from CSV (header ``x,y[,...]``) or ``.npy`` of shape ``(T, d)``.

    Parameters
    ----------
    path : str or Path
        The file.
    dim : int
        Expected dimension ``d``.
    world : World, optional
        When given, every point must lie within its bounds.

    Raises
    ------
    DemoError
        Naming the file and what is wrong.
    """
    source = str(path)
    demo = read_demo_array(path)
    if demo.ndim != 2 or demo.shape[1] != dim:
        raise DemoError(source, "<shape>", f"expected shape (T, {dim}), got {demo.shape}")
    if len(demo) < 2:
        raise DemoError(source, "<shape>", f"expected at least 2 points, got {len(demo)}")
    if world is not None and not world.in_bounds(demo).all():
        row = int(np.argmax(~world.in_bounds(demo)))
        raise DemoError(
            source,
            f"row {row}",
            f"{demo[row].tolist()} lies outside bounds {world.bounds.tolist()}",
        )
    return demo
