"""TO + a learned task on a pipe: the replay's legs become SQP legs (entry legs where a band is
entered late), a planned task holds its constraints and clearance, and ends at the far end."""

from __future__ import annotations

import numpy as np
import pytest

from cbnirl.analysis.jobs.fit import fit_world
from cbnirl.analysis.jobs.predict import run_task
from cbnirl.inference.planning import (
    LegSpec,
    PlanConfig,
    leg_specs,
    plan_far_end,
    plan_task,
    split_leg,
    waypoints,
)
from cbnirl.inference.replay.predict import PredictConfig
from cbnirl.inference.sampler.fit import FitConfig
from cbnirl.inference.tool_problem import arm_problem_config
from cbnirl.sim.arm.initial_poses import sample_initial_poses
from cbnirl.sim.arm.kinematics import ArmKinematics
from cbnirl.sim.arm.scene import ArmScene
from cbnirl.sim.pipe.world import load_pipe_world, pipe_world
from cbnirl.sim.sqp.solver import FeatureConstraint
from cbnirl.sim.tool.centerline import pipe_features
from cbnirl.sim.tool.roadmap import ToolRoadmapConfig
from cbnirl.sim.tool.space import split

ROADMAP = ToolRoadmapConfig(n_states=2500, seed=0)


@pytest.fixture(scope="module")
def task():
    cfg = FitConfig(method="cbnirl-subsets", eta=0.001, chains=2, warmup=50, samples=150)
    problem = arm_problem_config(roadmap=ROADMAP)
    run = fit_world(load_pipe_world("straight"), None, problem, cfg, progress=False)
    return run_task(run)


@pytest.fixture(scope="module")
def start():
    world = load_pipe_world("straight")
    poses = sample_initial_poses(world, 1, seed=5)
    p, u = split(poses.states, world.weight)
    return pipe_world(world.pipe, np.concatenate([p[0], u[0]])), poses.q[0]


def test_leg_specs_chain_to_the_goal(task, start) -> None:
    from cbnirl.inference.replay.tool import predict_pipe

    world, _ = start
    pred = predict_pipe(task, world, PredictConfig(roadmap=ROADMAP))
    specs = leg_specs(task, pred)
    assert specs and np.allclose(specs[-1].goal, pred.roadmap.states[pred.visited[-1]])
    for a, b in zip(specs[:-1], specs[1:], strict=True):
        np.testing.assert_allclose(a.goal, b.path[0])  # each leg starts where the last ended
    assert all(not s.constraints for s in specs if s.kind == "entry")


def test_planned_task_holds_its_constraints(task, start) -> None:
    world, q0 = start
    scene, kin = ArmScene(world.pipe), ArmKinematics()
    plan, _ = plan_task(task, world, q0, PredictConfig(roadmap=ROADMAP), PlanConfig(), scene, kin)
    assert plan.legs, plan.reason
    if plan.success:
        assert plan.reached_far_end
    for leg in plan.legs:
        if not leg.result.success:
            continue
        assert leg.result.dense_collision_free
        p, u = np.array([scene.clamp_pose(q) for q in leg.result.q]).transpose(1, 0, 2)
        f = pipe_features(world.pipe, p, u, world.start_position)
        names = ("progress", "distance_from_pipe", "centre_alignment", "relative_orientation")
        for c in leg.constraints:
            col = names.index(c.name)
            assert (np.abs(f[1:, col] - c.f_hat) <= c.zeta + 1e-3).all(), c


def test_human_baseline_reports_why_it_fails_or_reaches(start) -> None:
    world, q0 = start
    plan = plan_far_end(world, q0)
    assert len(plan.legs) == 1
    assert plan.success == (plan.reason == "")
    if plan.success:
        assert plan.reached_far_end and plan.legs[0].result.dense_collision_free


def test_own_entry_rule_enters_bands_first() -> None:
    from cbnirl.inference.replay.task import task_from_mode

    cfg = FitConfig(method="cbnirl-subsets", eta=0.001, chains=2, warmup=50, samples=150, seed=3)
    run = fit_world(
        load_pipe_world("straight"), None, arm_problem_config(roadmap=ROADMAP), cfg, progress=False
    )
    own = task_from_mode(run.problem, run.layout, run.result.mode, "own")
    entered = task_from_mode(run.problem, run.layout, run.result.mode, "own+entry")
    assert len(entered.partitions) >= len(own.partitions)
    constrained = [p for p in entered.partitions if p.columns.size]
    assert len(constrained) == sum(1 for p in own.partitions if p.columns.size)
    before = run.problem.features[run.problem.obs_states[0]]
    for j, part in enumerate(entered.partitions):
        if part.columns.size:
            inside = np.all(np.abs(before[part.columns] - part.mean) <= part.zeta)
            # a band the previous leg ends outside of is entered by an unconstrained leg
            assert inside or (j > 0 and entered.partitions[j - 1].columns.size == 0)
        before = part.subgoal_features
    with pytest.raises(ValueError, match="rule"):
        task_from_mode(run.problem, run.layout, run.result.mode, "bogus")


@pytest.mark.parametrize("n", [2, 5, 20, 21, 47])
def test_split_leg_cuts_long_bands_on_replay_states(n: int) -> None:
    rng = np.random.default_rng(n)
    path = rng.normal(size=(n, 6))
    cons = (FeatureConstraint("centre_alignment", 0.0, 0.01),)
    band = LegSpec("band", path[-1], cons, path)
    pieces = split_leg(band, 20)
    assert all(len(p.path) <= 20 for p in pieces)
    assert len(pieces) == (1 if n <= 20 else int(np.ceil((n - 1) / 19)))
    np.testing.assert_array_equal(
        np.vstack([pieces[0].path[:1], *[p.path[1:] for p in pieces]]), path
    )
    for p in pieces:
        np.testing.assert_array_equal(p.goal, p.path[-1])
        assert p.constraints == cons and p.kind == "band"
    # Unconstrained legs and a cap of 0 are left whole.
    assert split_leg(band._replace(kind="goal"), 20) == [band._replace(kind="goal")]
    assert split_leg(band, 0) == [band]


def test_band_init_uses_the_replay_where_a_constraint_holds_or_out_of_the_pipe(task, start) -> None:
    from cbnirl.inference.planning.guesses import initial_guess
    from cbnirl.inference.planning.legs import in_pipe
    from cbnirl.inference.replay.tool import predict_pipe
    from cbnirl.sim.arm.ik import tool_forward

    world, q0 = start
    pred = predict_pipe(task, world, PredictConfig(roadmap=ROADMAP))
    specs = leg_specs(task, pred)
    assert any(s.learned for s in specs)
    kin, cfg = ArmKinematics(), PlanConfig()
    for spec in specs:
        n = waypoints(spec, cfg)
        # A free leg that starts in the pipe gets TrajOpt's straight line: no roadmap path.
        inside = spec._replace(learned=False, outside=0)
        assert initial_guess(kin, world, None, inside, q0, cfg, "band", False) is None
        guess = initial_guess(kin, world, None, spec, q0, cfg, "band", False)
        if spec.learned and guess is not None:
            assert guess.shape == (n, 6)
            np.testing.assert_allclose(guess[0], q0)
        assert initial_guess(kin, world, None, spec, q0, cfg, "line", False) is None
    # The first (approach) leg: the replay up to the pipe, then the line to the goal.
    first = specs[0]._replace(learned=False)
    assert first.outside >= 2
    assert not in_pipe(world.features(first.path[: first.outside])).any()
    guess = initial_guess(kin, world, None, first, q0, cfg, "band", False)
    assert guess is not None and guess.shape == (waypoints(first, cfg), 6)
    p, u = tool_forward(kin, guess[-1:])
    goal_p, goal_u = split(first.goal, world.weight)
    np.testing.assert_allclose(p.numpy()[0], goal_p, atol=2e-3)
    assert abs(float(u.numpy()[0] @ goal_u)) > 0.99
    # The RRT's guess: from q0, collision free throughout, to the goal on the home branch.
    from cbnirl.sim.arm.joint_rrt import segment_free

    scene = ArmScene(world.pipe)
    guess = initial_guess(kin, world, scene, first, q0, cfg, "rrt", False)
    assert guess is not None and guess.shape == (cfg.max_waypoints, 6)
    np.testing.assert_allclose(guess[0], q0)
    assert all(segment_free(scene, a, b) for a, b in zip(guess[:-1], guess[1:], strict=True))
    p, u = tool_forward(kin, guess[-1:])
    np.testing.assert_allclose(p.numpy()[0], goal_p, atol=2e-3)
    assert float(u.numpy()[0] @ goal_u) > 0.99


def test_in_pipe_is_the_pipe_through_the_ring() -> None:
    from cbnirl.inference.planning.legs import RING_HOLE, _outside, in_pipe

    rng = np.random.default_rng(3)
    f = np.column_stack([rng.uniform(-0.5, 1.5, 200), rng.uniform(0, 1, 200),
                         rng.uniform(0, 3 * RING_HOLE, 200)])  # fmt: skip
    expected = (f[:, 0] > 0) & (f[:, 0] < 1) & (f[:, 2] < RING_HOLE)
    np.testing.assert_array_equal(in_pipe(f), expected)
    first = int(np.flatnonzero(expected)[0])
    assert _outside(f) == first and _outside(f[~expected]) == int((~expected).sum())


def test_threaded_allows_the_far_ends_tolerance_not_more() -> None:
    from cbnirl.inference.planning import is_threaded
    from cbnirl.sim.arm.ik import track_poses
    from cbnirl.sim.arm.scene import HOME_Q

    world, kin = load_pipe_world("straight"), ArmKinematics()
    a, b = world.pipe.centerline
    axis = (b - a) / np.linalg.norm(b - a)
    length = world.pipe.length

    def path(end: float, offset=(0.0, 0.0, 0.0)):  # along the centre line, from before it
        s = np.linspace(-0.05, end, 30)[:, None]
        q, ok = track_poses(kin, a + s * axis + np.asarray(offset), np.tile(axis, (30, 1)),
                            HOME_Q)  # fmt: skip
        assert ok.all()
        return q

    assert is_threaded(kin, world, path(length), reach=0.01)
    assert is_threaded(kin, world, path(length - 2e-6), reach=0.01)  # within the SQP's tol
    assert not is_threaded(kin, world, path(length - 0.03), reach=0.01)
    assert not is_threaded(kin, world, path(length, offset=(0.0, 0.0, 0.08)), reach=0.01)


def test_guesses_retry_learned_first_and_approach_legs_only() -> None:
    from cbnirl.inference.planning import guesses, is_approach

    path = np.zeros((3, 6))
    free = LegSpec("goal", path[-1], (), path, outside=2)  # an approach: mostly outside
    learned = free._replace(learned=True)
    cfg = PlanConfig()
    # Any approach gets the first leg's retries; a free leg along the pipe (a failing baseline
    # leg) is planned once.
    assert is_approach(free) and not is_approach(free._replace(outside=1))
    assert guesses(free, cfg, first=False) == ("band", "line", "home", "rrt")
    assert guesses(free._replace(outside=1), cfg, first=False) == ("band",)
    banded = learned._replace(kind="band", constraints=(FeatureConstraint("progress", 0.5, 0.1),))
    assert not is_approach(banded) and guesses(banded, cfg, first=False) == ("band", "line")
    assert guesses(free, cfg, first=True) == ("band", "line", "home", "rrt")
    assert guesses(learned, PlanConfig(retry=False), first=True) == ("band",)
    assert guesses(free._replace(outside=1), PlanConfig(init="replay"), first=False) == (
        "replay",
        "line",
    )
    assert guesses(free, PlanConfig(init="line"), first=True) == ("line", "home", "rrt")
    along = free._replace(outside=1)  # mostly along the pipe: no RRT round it
    assert guesses(along, cfg, first=True) == ("band", "line", "home")


def test_home_branch_guesses_also_pull_the_legs_end_there(task, start, monkeypatch) -> None:
    from cbnirl.inference.planning import solve
    from cbnirl.inference.planning.guesses import home_ik
    from cbnirl.inference.replay.tool import predict_pipe

    world, q0 = start
    pred = predict_pipe(task, world, PredictConfig(roadmap=ROADMAP))
    spec = leg_specs(task, pred)[0]
    spec = spec._replace(outside=len(spec.path))  # an approach: the RRT is among its guesses
    kin, cfg = ArmKinematics(), PlanConfig()
    scene = ArmScene(world.pipe)
    asked = []  # every guess fails (no SQP is run): all of them are asked for
    monkeypatch.setattr(solve, "plan_leg", lambda problem, config: _failed(asked, problem))
    solve._plan_spec(spec, world, q0, cfg, scene, kin, last=False, approach=False, first=True)
    home = home_ik(kin, world, spec, q0)
    assert home is not None
    postures = {p.goal_posture is not None for p in asked}
    assert postures == {True, False}
    for problem in asked:
        if problem.goal_posture is not None:  # the "home" and "rrt" guesses
            np.testing.assert_array_equal(problem.goal_posture, home)
            np.testing.assert_allclose(problem.initial[-1], home, atol=1e-9)
    assert len(asked) == 4  # band, line, home, rrt: none the same as another
    # On the home branch's retry, every guess of the approach is pulled there.
    asked.clear()
    solve._plan_spec(spec, world, q0, cfg, scene, kin, last=False, approach=True, first=True)
    assert asked and all(p.goal_posture is not None for p in asked)
    asked.clear()
    no_pull = PlanConfig(posture_weight=0.0)
    solve._plan_spec(spec, world, q0, no_pull, scene, kin, last=False, approach=True, first=True)
    assert all(p.goal_posture is None for p in asked)


def _failed(asked, problem):
    from cbnirl.sim.sqp.solver import SQPResult

    asked.append(problem)
    q = np.zeros((problem.n_waypoints, 6)) if problem.initial is None else problem.initial
    return SQPResult(q, False, None, False, 0, 0, 0.0, 0.0, "not converged (test)", 1.0, 0, None)


def test_a_band_leg_that_fails_is_planned_again_widened(task, start, monkeypatch) -> None:
    """A banded leg whose SQP fails from a guess is planned from the same guess with every zeta
    times ``widen`` before the next guess; the plan's leg records the scale and the band held."""
    from cbnirl.inference.planning import solve
    from cbnirl.inference.replay.tool import predict_pipe
    from cbnirl.sim.sqp.solver import SQPResult

    world, q0 = start
    pred = predict_pipe(task, world, PredictConfig(roadmap=ROADMAP))
    band = (FeatureConstraint("relative_orientation", 0.05, 0.1),)
    spec = leg_specs(task, pred)[0]._replace(kind="band", constraints=band, learned=True)
    zetas = np.array([c.zeta for c in spec.constraints])
    asked = []

    def wide_enough(problem, config):  # succeeds only with the band 1.5 times as wide
        asked.append(np.array([c.zeta for c in problem.constraints]))
        ok = bool(np.all(asked[-1] >= 1.5 * zetas - 1e-12))
        q = problem.initial if problem.initial is not None else np.tile(q0, (4, 1))
        return SQPResult(q, ok, None, ok, 1, 1, 0.0, 0.0, "" if ok else "stalled", 1.0, 0, None)

    monkeypatch.setattr(solve, "plan_leg", wide_enough)
    scene, kin = ArmScene(world.pipe), ArmKinematics()
    result, scale = solve._plan_spec(spec, world, q0, PlanConfig(), scene, kin, False, False)
    assert result.success and scale == 1.5
    np.testing.assert_allclose(asked[0], zetas)  # first as learned, then widened
    np.testing.assert_allclose(asked[1], 1.5 * zetas)
    assert len(asked) == 2  # the widened try succeeded: no other guess
    plan = solve.plan_specs([spec], world, q0, PlanConfig(), scene, kin)
    assert plan.legs[0].zeta_scale == 1.5
    np.testing.assert_allclose([c.zeta for c in plan.legs[0].constraints], 1.5 * zetas)
    asked.clear()  # widen=1: never widened, every guess fails
    result, scale = solve._plan_spec(
        spec, world, q0, PlanConfig(widen=1.0), scene, kin, False, False
    )
    assert not result.success and scale == 1.0
    assert all(np.allclose(z, zetas) for z in asked)
    # A free leg is never widened (it has no band): one SQP run per guess.
    asked.clear()
    free = spec._replace(constraints=())
    solve._plan_spec(free, world, q0, PlanConfig(), scene, kin, False, False)
    assert all(z.size == 0 for z in asked)
    with pytest.raises(ValueError, match="widen"):
        PlanConfig(widen=0.5).validate()
