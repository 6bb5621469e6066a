"""Prediction in a new world: subgoal remapping, band relaxation, centred planning, walls."""

from __future__ import annotations

import numpy as np
import pytest

from cbnirl.inference.replay.predict import (
    PredictConfig,
    band_mask,
    count_collisions,
    predict,
    reachable,
    rollout,
)
from cbnirl.inference.replay.task import (
    LearnedPartition,
    LearnedTask,
    replay_legs,
    task_from_dict,
    task_to_dict,
)
from cbnirl.inference.sampler.posterior import Mode
from cbnirl.models.errors import ModelInputError
from cbnirl.models.value_iteration import hop_distances
from cbnirl.sim.errors import InputError
from cbnirl.sim.plane.builtins import semicircle, sinusoid
from cbnirl.sim.plane.features import feature_names, features
from cbnirl.sim.plane.roadmap import RoadmapConfig, build_roadmap

RATIO = 0  # column of wall_ratio among the passage features


@pytest.fixture(scope="module")
def passage():
    world = sinusoid(2.0, 1.2, 0.4)
    roadmap = build_roadmap(world, RoadmapConfig(n_states=1500, seed=5), progress=False)
    return world, roadmap


def _part(world, point, columns=(), mean=(), zeta=()) -> LearnedPartition:
    return LearnedPartition(
        features(world, np.asarray(point, float))[0],
        np.asarray(columns, dtype=np.int64),
        np.asarray(mean, float),
        np.asarray(zeta, float),
        np.asarray(mean, float),
    )


def _task(world, *parts) -> LearnedTask:
    return LearnedTask(feature_names(world), tuple(parts), 0.95, 1.0)


def test_unconstrained_leg_is_a_shortest_path_to_the_remapped_goal(passage) -> None:
    world, rm = passage
    pred = rollout(_task(world, _part(world, world.goal)), world, rm, PredictConfig())
    (leg,) = pred.legs
    assert leg.subgoal == rm.goal and leg.feature_distance == pytest.approx(0.0)
    assert pred.reached_goal and pred.visited[0] == rm.start and pred.visited[-1] == rm.goal
    hops = hop_distances(rm.neighbors, ~rm.collision, np.array([rm.goal]))[0]
    assert len(pred.visited) - 1 == hops[rm.start]
    # Every move is a roadmap edge.
    for a, b in zip(pred.visited[:-1], pred.visited[1:], strict=True):
        assert b in rm.neighbors[a]


def test_constrained_leg_stays_in_its_band_and_walls_are_never_crossed(passage) -> None:
    world, rm = passage
    part = _part(world, world.goal, [RATIO], [0.5], [0.2])
    pred = rollout(_task(world, part), world, rm, PredictConfig())
    (leg,) = pred.legs
    assert pred.reached_goal and pred.collisions == 0
    assert leg.band_scale == 1.0 and leg.plan_scale <= 1.0
    ratio = rm.features[pred.visited[1:], RATIO]
    assert np.all(np.abs(ratio - 0.5) <= 0.2 * leg.plan_scale + 1e-12)
    assert count_collisions(world, rm.states[pred.visited]) == 0


def test_centred_planning_keeps_closer_to_the_mean_than_the_plain_band(passage) -> None:
    world, rm = passage
    part = _part(world, world.goal, [RATIO], [0.5], [0.3])
    plain = rollout(_task(world, part), world, rm, PredictConfig(tighten=()))
    centred = rollout(_task(world, part), world, rm, PredictConfig())
    dev = lambda p: np.mean(np.abs(rm.features[p.visited, RATIO] - 0.5))  # noqa: E731
    assert centred.legs[0].plan_scale < 1.0 and plain.legs[0].plan_scale == 1.0
    assert dev(centred) < dev(plain)


def test_an_unreachable_band_is_relaxed_step_by_step_and_recorded(passage) -> None:
    world, rm = passage
    # Truncation (eq. 2) only enters a band through an edge, so a band is reachable only if
    # it holds a neighbour of the start. Put its lower edge just above every neighbour.
    nb = rm.neighbors[rm.start]
    free_nb = nb[~rm.collision[nb]]
    best = int(free_nb[np.argmax(rm.features[free_nb, RATIO])])
    top = float(rm.features[best, RATIO])
    # The subgoal looks like that neighbour, so the widened band holds a perfect match.
    part = _part(world, rm.states[best], [RATIO], [top + 0.055], [0.05])
    pred = rollout(_task(world, part), world, rm, PredictConfig())
    (leg,) = pred.legs
    assert leg.band_scale is not None and leg.band_scale > 1.0
    free = ~rm.collision
    at_one = band_mask(rm.features, part, 1.0) & free
    assert not np.any(reachable(rm.neighbors, at_one, rm.start) & at_one)
    widened = band_mask(rm.features, part, leg.band_scale) & free
    assert widened[leg.subgoal] and reachable(rm.neighbors, widened, rm.start)[leg.subgoal]
    assert leg.subgoal == best and leg.feature_distance == pytest.approx(0.0)


def test_a_band_broken_before_the_subgoal_is_widened_until_it_links(passage) -> None:
    world, rm = passage
    # A narrow band about the centre line: the goal's features are matched in it, but the
    # band breaks somewhere along a 1500-state passage; the replay widens it and records how.
    part = _part(world, world.goal, [RATIO], [0.5], [0.02])
    pred = rollout(_task(world, part), world, rm, PredictConfig())
    (leg,) = pred.legs
    assert pred.reached_goal and leg.subgoal == rm.goal
    assert leg.band_scale is None or leg.band_scale > 1.0  # widened (or, at worst, dropped)
    free = ~rm.collision
    narrow = band_mask(rm.features, part, 1.0) & free
    assert not (reachable(rm.neighbors, narrow | (np.arange(len(free)) == rm.goal), rm.start))[
        rm.goal
    ]


def test_a_band_no_state_meets_is_dropped_not_random_walked(passage) -> None:
    world, rm = passage
    part = _part(world, world.goal, [RATIO], [5.0], [0.01])
    pred = rollout(_task(world, part), world, rm, PredictConfig())
    (leg,) = pred.legs
    assert leg.constrained and leg.band_scale is None and leg.plan_scale is None
    assert pred.reached_goal and len(pred.visited) < 200


def test_partitions_switch_in_order_and_the_goal_ends_the_replay(passage) -> None:
    world, rm = passage
    mid = np.array([30.0, 30.0 + 5.0 * 2.0 * np.sin(1.2 * np.pi / 2 + 0.4) / 2.0])
    task = _task(world, _part(world, mid), _part(world, world.goal), _part(world, world.start))
    pred = rollout(task, world, rm, PredictConfig())
    assert len(pred.legs) == 2  # the third leg (back to the start) never runs
    first = pred.legs[0].subgoal
    assert first in pred.visited and pred.visited[-1] == rm.goal
    assert np.flatnonzero(pred.visited == first)[0] < len(pred.visited) - 1


def test_a_subgoal_with_no_counterpart_is_skipped_only_past_skip_distance(passage) -> None:
    world, rm = passage
    mid = np.array([30.0, 30.0 + 5.0 * 2.0 * np.sin(1.2 * np.pi / 2 + 0.4) / 2.0])
    near = _part(world, mid)
    far = near._replace(subgoal_features=near.subgoal_features + 7.0)  # no state is like it
    task = _task(world, far, _part(world, world.goal))
    driven = rollout(task, world, rm, PredictConfig())  # None: the nearest match is driven to
    assert not driven.legs[0].skipped and driven.legs[0].steps > 0
    dist = driven.legs[0].feature_distance
    skip = rollout(task, world, rm, PredictConfig(skip_distance=dist - 1e-6))
    assert skip.legs[0].skipped and skip.legs[0].steps == 0 and skip.legs[0].reached
    assert skip.reached_goal and skip.visited[-1] == rm.goal
    assert np.array_equal(skip.visited, rollout(_task(world, task.partitions[1]), world, rm,
                                                PredictConfig()).visited)  # fmt: skip
    kept = rollout(task, world, rm, PredictConfig(skip_distance=dist + 1e-6))
    assert np.array_equal(kept.visited, driven.visited) and not kept.legs[0].skipped
    # A match within reach is never skipped.
    assert (
        not rollout(_task(world, near), world, rm, PredictConfig(skip_distance=1.0)).legs[0].skipped
    )


def test_prediction_is_reproducible_and_seeded(passage) -> None:
    world, _ = passage
    task = _task(world, _part(world, world.goal, [RATIO], [0.5], [0.2]))
    cfg = PredictConfig(seed=2, roadmap=RoadmapConfig(n_states=1200))
    a, b = predict(task, world, cfg), predict(task, world, cfg)
    assert np.array_equal(a.positions, b.positions)
    c = predict(task, world, PredictConfig(seed=3, roadmap=RoadmapConfig(n_states=1200)))
    assert not np.array_equal(a.roadmap.states, c.roadmap.states)


def test_a_task_only_replays_in_a_world_with_the_same_features(passage) -> None:
    world, _ = passage
    task = _task(world, _part(world, world.goal))
    with pytest.raises(InputError, match="differ from the training"):
        predict(task, semicircle(), PredictConfig(roadmap=RoadmapConfig(n_states=500)))


BAD_SETTINGS = [{"tighten": (1.5,)}, {"relax": (0.5,)}, {"max_steps": 0}, {"skip_distance": 0.0}]


@pytest.mark.parametrize("bad", BAD_SETTINGS, ids=str)
def test_bad_prediction_settings_are_named(bad) -> None:
    with pytest.raises(ModelInputError, match=next(iter(bad))):
        PredictConfig(**bad).validate()


def test_reachable_follows_edges_into_the_mask_only() -> None:
    nb = np.array([[1, 0], [2, 1], [3, 2], [3, 3]])
    mask = np.array([True, True, False, True])
    assert reachable(nb, mask, 0).tolist() == [True, True, False, False]
    assert reachable(nb, np.ones(4, bool), 0).all()


def _toy_problem(n_obs: int):
    """A Problem whose observations visit states 0..n_obs in order (only what replay reads)."""
    from types import SimpleNamespace

    return SimpleNamespace(obs_states=np.arange(n_obs), subgoals=np.arange(n_obs + 1))


def test_replay_legs_follow_the_demonstration_with_each_stretch_s_constraint() -> None:
    # Partition 0: unconstrained, subgoal 6, owns two late observations; partition 1: row 2,
    # subgoal 9 (the end), owns the rest. The way to subgoal 6 is the stretch 0..5, which
    # partition 1's constraint governs; the way from 6 to 9 as well.
    mode = Mode(((6, 0), (9, 2)), np.array([1, 1, 1, 1, 1, 0, 0, 1, 1]), 1.0, 1.0, {2: 1.0})
    legs = replay_legs(_toy_problem(9), mode)
    assert [(leg.subgoal, leg.row) for leg in legs] == [(6, 2), (9, 2)]
    assert legs[0].members.tolist() == [0, 1, 2, 3, 4]
    assert legs[1].members.tolist() == [7, 8]


def test_replay_legs_visit_every_subgoal_once_in_demonstration_order() -> None:
    # Interleaved BN-IRL-like partitions: subgoals 2, 5, 8 visited in that order whatever the
    # labels; a subgoal at the start (0) is a zero-length first leg.
    mode = Mode(
        ((8, 0), (0, 0), (5, 0), (2, 0)), np.array([0, 3, 1, 2, 0, 2, 3, 0]), 1.0, 1.0, {4: 1}
    )
    legs = replay_legs(_toy_problem(8), mode)
    assert [leg.subgoal for leg in legs] == [0, 2, 5, 8]
    assert legs[0].members.size == 0 and all(leg.row == 0 for leg in legs)


def test_an_entry_leg_ends_where_the_demonstration_entered_the_band() -> None:
    # Ten observations; feature 0 is in the band (|f - 0| <= 0.1) from observation 3 on,
    # feature 1 says which observation a state is. The band's partition (subgoal 9, row 1) owns
    # observations scattered from the start, its first member in the band being 7; the
    # demonstration entered the band at 3, on the way from subgoal 2. The entry leg ends at 3.
    from types import SimpleNamespace

    from cbnirl.inference.replay.task import task_from_mode
    from cbnirl.models.layout import ConstraintLayout

    f = np.stack([np.r_[np.ones(3), np.zeros(8)], np.arange(11.0)], axis=1)
    problem = SimpleNamespace(
        obs_states=np.arange(10), subgoals=np.arange(11), features=f,
        candidate_features=np.array([0]), feature_grid=np.zeros((1, 1)), zeta=np.array([0.1]),
        feature_names=("band", "index"), gamma=0.95, p_success=1.0,
    )  # fmt: skip
    layout = ConstraintLayout("all", 1, np.array([[0], [1]]), np.array([[False], [True]]),
                              np.array([-1, 0]))  # fmt: skip
    owner = np.array([1, 1, 0, 0, 0, 0, 0, 1, 1, 0])
    mode = Mode(((2, 0), (9, 1)), owner, 1.0, 1.0, {2: 1.0})
    task = task_from_mode(problem, layout, mode, "own+entry")
    assert [p.columns.tolist() for p in task.partitions] == [[], [], [0]]
    assert task.partitions[1].subgoal_features.tolist() == [0.0, 3.0]
    # Where the stretch never enters the band, the partition's own first member in it does.
    f[3:7, 0] = 1.0
    owner[7:9] = 0
    owner[9] = 1
    mode = Mode(((2, 0), (6, 1)), owner, 1.0, 1.0, {2: 1.0})
    task = task_from_mode(problem, layout, mode, "own+entry")
    assert task.partitions[1].subgoal_features.tolist() == [0.0, 9.0]


def test_own_stretch_gives_an_unconstrained_subgoal_the_band_of_its_way() -> None:
    # Partition 0 (row 0) owns subgoal 6 and observations 0, 1, 6; partition 1 (row 2) owns the
    # end and observations 2..5 and 7, 8. The way to subgoal 6 (0..5) is mostly row 2.
    from cbnirl.inference.replay.task import own_legs

    mode = Mode(((6, 0), (9, 2)), np.array([0, 0, 1, 1, 1, 1, 0, 1, 1]), 1.0, 1.0, {2: 1.0})
    own = own_legs(_toy_problem(9), mode)
    assert [(leg.subgoal, leg.row) for leg in own] == [(6, 0), (9, 2)]
    legs = own_legs(_toy_problem(9), mode, stretch=True)
    assert [(leg.subgoal, leg.row) for leg in legs] == [(6, 2), (9, 2)]
    assert legs[0].members.tolist() == [2, 3, 4, 5]  # the way's observations of that row
    assert legs[1].members.tolist() == own[1].members.tolist()  # a banded partition keeps its own
    # A way mostly unconstrained keeps the subgoal unconstrained.
    mode = Mode(((6, 0), (9, 2)), np.array([0, 0, 0, 0, 1, 1, 0, 1, 1]), 1.0, 1.0, {2: 1.0})
    assert own_legs(_toy_problem(9), mode, stretch=True)[0].row == 0


def test_each_stretch_takes_the_constraint_of_the_partitions_that_own_it() -> None:
    mode = Mode(((3, 1), (4, 2)), np.array([0, 0, 0, 1]), 1.0, 1.0, {2: 1.0})
    legs = replay_legs(_toy_problem(4), mode)
    assert [(leg.subgoal, leg.row) for leg in legs] == [(3, 1), (4, 2)]


def test_a_replay_that_ends_short_of_the_goal_closes_with_a_finishing_leg(passage) -> None:
    world, rm = passage
    mid = np.array([30.0, 30.0 + 5.0 * 2.0 * np.sin(1.2 * np.pi / 2 + 0.4) / 2.0])
    finish = _part(world, world.goal, [RATIO], [0.5], [0.2])
    task = _task(world, _part(world, mid))._replace(finish=finish)
    pred = rollout(task, world, rm, PredictConfig())
    assert [leg.finish for leg in pred.legs] == [False, True]
    assert pred.reached_goal and pred.visited[-1] == rm.goal


def test_task_json_round_trip(passage) -> None:
    world, _ = passage
    task = _task(world, _part(world, world.start), _part(world, world.goal, [RATIO], [0.5], [0.2]))
    task = task._replace(finish=_part(world, world.goal))
    back = task_from_dict(task_to_dict(task))
    assert back.feature_names == task.feature_names
    for p, q in zip((*task.partitions, task.finish), (*back.partitions, back.finish), strict=True):
        for a, b in zip(p, q, strict=True):
            assert np.array_equal(a, b)


def test_a_start_walled_off_from_the_goal_is_a_clear_error() -> None:
    from cbnirl.sim.errors import RoadmapError
    from cbnirl.sim.plane.worlds import world_from_dict

    ring = [[8 + 4 * np.cos(a), 30 + 4 * np.sin(a)] for a in np.linspace(0, 2 * np.pi, 40)]
    world = world_from_dict(
        {
            "type": "walls",
            "bounds": [0, 0, 60, 60],
            "walls": [ring],
            "start": [8, 30],
            "goal": [50, 30],
        },  # fmt: skip
        "ring.json",
    )
    task = _task(world, _part(world, world.goal))
    cfg = PredictConfig(roadmap=RoadmapConfig(n_states=400, max_rounds=5))
    with pytest.raises(RoadmapError, match="ring.json.*could not be connected"):
        predict(task, world, cfg)


def test_the_centre_of_a_learned_band_is_where_the_partition_s_observations_were() -> None:
    from cbnirl.inference.problem import ProblemConfig, prepare
    from cbnirl.inference.replay.task import task_from_mode
    from cbnirl.models.layout import constraint_layout

    world = sinusoid(1.5, 1.5, 0.0)
    cfg = ProblemConfig(roadmap=RoadmapConfig(n_states=1500, seed=2), features=("wall_ratio",))
    problem = prepare(world, None, cfg, progress=False).problem
    layout = constraint_layout(1, len(problem.feature_grid))
    n, g_last = len(problem.obs_states), len(problem.subgoals) - 1
    half = n // 2
    assignment = np.array([0] * half + [1] * (n - half))
    mode = Mode(((g_last // 2, 1), (g_last, 3)), assignment, 1.0, 1.0, {2: 1.0})
    task = task_from_mode(problem, layout, mode)
    ratio = problem.features[problem.obs_states, 0]
    first, second = task.partitions
    for part, members in ((first, ratio[:half]), (second, ratio[half:])):
        lo, hi = part.mean - part.zeta, part.mean + part.zeta
        assert part.centre == pytest.approx(np.clip(members.mean(), lo, hi))
    assert task.finish.mean == pytest.approx(second.mean)
    assert task.finish.subgoal_features == pytest.approx(problem.features[problem.subgoals[-1]])


def _held_problem():
    """Ten observations of three features: 0 is the first band's (held from observation 5 on),
    1 the second band's (held throughout, at 0.02), 2 is named ``collision``."""
    from types import SimpleNamespace

    f = np.zeros((11, 3))
    f[:5, 0] = 1.0
    f[:, 1] = 0.02
    return SimpleNamespace(
        obs_states=np.arange(10), subgoals=np.arange(11), features=f,
        candidate_features=np.array([0, 1, 2]), feature_grid=np.zeros((1, 3)),
        zeta=np.array([0.1, 0.05, 0.1]), feature_names=("a", "b", "collision"),
        gamma=0.95, p_success=1.0,
    )  # fmt: skip


def test_own_held_adds_the_bands_the_demonstration_held_on_each_way() -> None:
    # Rows: 1 constrains feature 0, 2 feature 1, 3 the collision column. Partition 0 (row 1)
    # owns subgoal 4 and observations 0..3, partition 1 (row 2) the end and 4..9, partition
    # 2 (row 3) subgoal 7 and no observation. The ways: 0..3 to subgoal 4, 4..6 to 7, 7..8 to
    # 9. Feature 1's band held all along: added to every leg without it; feature 0's from
    # observation 5 on: added to the way 7..8 only.
    from cbnirl.inference.replay.task import task_from_mode
    from cbnirl.models.layout import ConstraintLayout

    problem = _held_problem()
    features = np.array([[False] * 3, [True, False, False], [False, True, False],
                         [False, False, True]])  # fmt: skip
    layout = ConstraintLayout("all", 3, np.array([[0], [1], [2], [3]]), features,
                              np.array([-1, 0, 0, 0]))  # fmt: skip
    owner = np.array([0, 0, 0, 0, 1, 1, 1, 1, 1, 1])
    mode = Mode(((4, 1), (9, 2), (7, 3)), owner, 1.0, 1.0, {3: 1.0})
    own = task_from_mode(problem, layout, mode, "own+stretch")
    held = task_from_mode(problem, layout, mode, "own+held", ("collision",))
    assert [p.columns.tolist() for p in own.partitions] == [[0], [2], [1]]
    # The first leg keeps its own band and gains feature 1, centred where its way was.
    assert [p.columns.tolist() for p in held.partitions] == [[0, 1], [2, 1], [1, 0]]
    np.testing.assert_allclose(held.partitions[0].zeta, [0.1, 0.05])
    np.testing.assert_allclose(held.partitions[0].band_centre, [0.1, 0.02])  # own: clipped
    # Not excluded, the collision column is held too (the way 7..8 has it at 0).
    every = task_from_mode(problem, layout, mode, "own+held")
    assert every.partitions[2].columns.tolist() == [1, 0, 2]
    # A way that leaves a band does not gain it.
    problem.features[2, 1] = 0.2
    held = task_from_mode(problem, layout, mode, "own+held", ("collision",))
    assert held.partitions[0].columns.tolist() == [0]


def test_held_bands_take_the_band_nearest_the_way() -> None:
    from cbnirl.inference.replay.task import LearnedPartition, held_bands

    problem = _held_problem()
    empty = np.zeros(0)
    free = LearnedPartition(problem.features[3], np.zeros(0, np.int64), empty, empty, empty)

    def band(mean: float) -> LearnedPartition:
        return LearnedPartition(problem.features[3], np.array([1]), np.array([mean]),
                                np.array([0.05]), None)  # fmt: skip

    way = np.arange(0, 10)
    out = held_bands(problem, free, [band(0.0), band(0.03), band(0.5)], way)
    assert out.columns.tolist() == [1] and out.mean.tolist() == [0.03]
    assert held_bands(problem, free, [band(0.5)], way) is free
    assert held_bands(problem, free, [band(0.03)], np.zeros(0, np.int64)) is free


def test_replay_legs_carry_their_stretch() -> None:
    from cbnirl.inference.replay.task import own_legs

    mode = Mode(((6, 0), (9, 2)), np.array([0, 0, 1, 1, 1, 1, 0, 1, 1]), 1.0, 1.0, {2: 1.0})
    for legs in (own_legs(_toy_problem(9), mode), replay_legs(_toy_problem(9), mode)):
        assert [leg.stretch.tolist() for leg in legs] == [list(range(6)), [6, 7, 8]]
