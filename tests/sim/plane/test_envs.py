"""The gymnasium environments cbnirl/Semicircle-v0 and cbnirl/Passage-v0 and the scripted agents."""

import importlib
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cbnirl.sim.plane.envs
from cbnirl.sim.plane.agents import WaypointAgent, record_demo, run_agent
from cbnirl.sim.plane.builtins import sinusoid
from cbnirl.sim.plane.demos import expert_demo
from cbnirl.sim.plane.envs import WorldEnv

SEMI = "cbnirl/Semicircle-v0"
PASSAGE = "cbnirl/Passage-v0"
CENTRE = np.array([30.0, 15.0])  # the semicircle wall's centre, radius 26.4


def make(env_id: str, **kwargs) -> gym.Env:
    return gym.make(env_id, **kwargs)


def act(delta) -> np.ndarray:
    """The action for a displacement ``delta`` with the default max_step 2."""
    return (np.asarray(delta, dtype=float) / 2.0).astype(np.float32)


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        (SEMI, {}),
        (PASSAGE, {}),
        (PASSAGE, {"randomize": True}),
        (SEMI, {"render_mode": "rgb_array"}),
    ],
)
def test_check_env_passes(env_id, kwargs):
    env = make(env_id, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # gymnasium's checker reports problems as warnings
        check_env(env.unwrapped)


def test_registration_and_spaces():
    importlib.reload(cbnirl.sim.plane.envs)  # re-registering must not raise
    env = make(SEMI)
    assert env.spec.max_episode_steps == 500
    assert env.observation_space.shape == (4,)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(obs, [8.0, 15.0, 52.0, 15.0])
    assert info["blocked"] is False


def test_passage_parameters_and_world_kwarg():
    env = make(PASSAGE, h=2.0, w=1.0, theta0=0.5)
    assert env.unwrapped.world.params == {"h": 2.0, "w": 1.0, "theta0": 0.5}
    world = sinusoid(1.0, 2.0, -1.0)
    assert make(PASSAGE, world=world).unwrapped.world is world
    assert make(SEMI, world="sinusoid:h=1").unwrapped.world.kind == "passage"
    with pytest.raises(ValueError, match="sinusoid"):
        make(SEMI, h=1.0)
    with pytest.raises(ValueError, match="randomize"):
        make(SEMI, randomize=True)


def rollout(env: gym.Env, seed: int, n: int = 20) -> tuple[np.ndarray, list[float]]:
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    observations, rewards = [obs], []
    for _ in range(n):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.asarray(observations), rewards


@pytest.mark.parametrize("kwargs", [{}, {"randomize": True}])
def test_seeded_episodes_are_deterministic(kwargs):
    a, b = make(PASSAGE, **kwargs), make(PASSAGE, **kwargs)
    obs_a, rew_a = rollout(a, seed=7)
    obs_b, rew_b = rollout(b, seed=7)
    np.testing.assert_array_equal(obs_a, obs_b)
    assert rew_a == rew_b


def test_randomize_draws_a_new_passage_per_reset():
    env = make(PASSAGE, randomize=True)
    drawn = []
    for seed in range(5):
        env.reset(seed=seed)
        drawn.append(env.unwrapped.world.params)
    assert len({tuple(p.values()) for p in drawn}) == 5
    for p in drawn:
        assert 0.5 <= p["h"] <= 3 and 0.5 <= p["w"] <= 3 and -math.pi <= p["theta0"] <= math.pi
    env.reset(seed=3)
    assert env.unwrapped.world.params == drawn[3]


def test_semicircle_wall_blocks_a_crossing_move():
    env = make(SEMI)
    inside, outside = CENTRE + [0.0, 25.5], CENTRE + [0.0, 27.3]  # 0.9 either side of the wall
    env.reset(options={"start": inside})
    obs, reward, terminated, _, info = env.step(act(outside - inside))
    assert info["blocked"] and reward == 0.0 and not terminated
    np.testing.assert_array_equal(info["position"], inside)
    # The same length of move away from the wall happens.
    obs, reward, _, _, info = env.step(act(inside - outside))
    assert not info["blocked"]
    np.testing.assert_allclose(obs[:2], inside - [0.0, 1.8], atol=1e-5)
    assert reward == pytest.approx(-1.8, abs=1e-6)


def test_semicircle_move_ending_inside_the_wall_is_blocked():
    env = make(SEMI)
    start = CENTRE + [0.0, 25.5]
    env.reset(options={"start": start})
    _, _, _, _, info = env.step(act([0.0, 0.7]))  # ends 0.2 below the centre line
    assert info["blocked"]
    np.testing.assert_array_equal(info["position"], start)


def test_passage_wall_blocks_a_crossing_move():
    env = make(PASSAGE)
    world = env.unwrapped.world
    wall = world.walls[0]
    tangent = wall[101] - wall[99]
    normal = np.array([-tangent[1], tangent[0]]) / np.linalg.norm(tangent)
    a, b = wall[100] - 0.9 * normal, wall[100] + 0.9 * normal
    assert not world.in_collision(np.stack([a, b])).any()
    env.reset(options={"start": a})
    _, _, _, _, info = env.step(act(b - a))
    assert info["blocked"]
    np.testing.assert_array_equal(info["position"], a)
    _, _, _, _, info = env.step(act(0.5 * (a - b)))  # away from the wall, into the passage
    assert not info["blocked"] and info["moved"] == pytest.approx(0.9)


def test_long_actions_are_clipped_to_max_step():
    env = make(SEMI)
    env.reset()
    _, reward, _, _, info = env.step(np.array([1.0, 1.0], dtype=np.float32))
    assert info["moved"] == pytest.approx(2.0) and reward == pytest.approx(-2.0)
    np.testing.assert_allclose(info["position"], [8.0 + math.sqrt(2), 15.0 + math.sqrt(2)])
    _, _, _, _, info = env.step(np.array([50.0, 0.0], dtype=np.float32))
    assert info["moved"] == pytest.approx(2.0)
    env = make(SEMI, max_step=0.5)
    env.reset()
    _, _, _, _, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert info["moved"] == pytest.approx(0.5)


def test_moves_are_clipped_to_the_bounds():
    env = make(SEMI)
    env.reset(options={"start": [59.0, 40.0]})
    obs, _, _, _, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert not info["blocked"] and info["moved"] == pytest.approx(1.0)
    np.testing.assert_allclose(obs[:2], [60.0, 40.0])
    assert env.observation_space.contains(obs)


def test_reaching_the_goal_terminates_with_the_bonus():
    env = make(SEMI)
    env.reset(options={"start": [50.5, 15.0]})
    _, reward, terminated, truncated, info = env.step(act([1.0, 0.0]))
    assert terminated and not truncated
    assert reward == pytest.approx(10.0 - 1.0)
    assert info["goal_distance"] == pytest.approx(0.5)


def test_time_limit_truncates():
    env = make(SEMI, max_episode_steps=3)
    env.reset()
    for _ in range(3):
        _, _, terminated, truncated, _ = env.step(np.zeros(2, dtype=np.float32))
    assert truncated and not terminated


def test_bad_start_and_action_are_rejected():
    env = make(SEMI)
    with pytest.raises(ValueError, match="inside a wall"):
        env.reset(options={"start": CENTRE + [0.0, 26.4]})
    env.reset()
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0], dtype=np.float32))


@pytest.mark.parametrize("env_id", [SEMI, PASSAGE])
def test_render_returns_an_rgb_image(env_id):
    env = make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    for _ in range(5):
        env.step(np.array([1.0, 0.0], dtype=np.float32))
    image = env.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    assert image.shape == first.shape and not np.array_equal(image, first)  # the path is drawn
    assert make(env_id).unwrapped.render() is None  # no render_mode
    env.close()


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [(SEMI, {}), (PASSAGE, {}), (PASSAGE, {"h": 3.0, "w": 3.0, "theta0": 1.0})],
)
def test_record_demo_reaches_the_goal_unblocked(env_id, kwargs):
    env = make(env_id, **kwargs)
    demo = record_demo(env, seed=0)
    world = env.unwrapped.world
    assert demo.shape[1] == 2 and len(demo) < 500
    np.testing.assert_allclose(demo[0], world.start)
    assert np.linalg.norm(demo[-1] - world.goal) <= 1.0
    assert not world.in_collision(demo).any()
    assert not world.blocked(demo[:-1], demo[1:]).any()


def test_record_demo_follows_the_randomized_passage():
    env = make(PASSAGE, randomize=True)
    demo = record_demo(env, seed=11)
    world = env.unwrapped.world
    np.testing.assert_allclose(demo[0], world.start)
    assert np.linalg.norm(demo[-1] - world.goal) <= 1.0


@pytest.mark.parametrize("env_id", [SEMI, PASSAGE])
def test_waypoint_agent_on_the_expert_never_collides(env_id):
    env = make(env_id)
    env.reset(seed=0)
    expert = expert_demo(env.unwrapped.world)
    positions, info = run_agent(env, WaypointAgent(expert), seed=0)
    assert info["reached_goal"] and info["blocked"] == 0 and not info["truncated"]
    assert info["steps"] == len(positions) - 1
    # The executed path stays on the expert: every position is near one of its points.
    gaps = np.linalg.norm(positions[:, None] - expert[None], axis=2).min(axis=1)
    assert gaps.max() < 0.5


def test_waypoint_agent_stops_after_its_last_waypoint():
    env = make(SEMI)
    short = np.array([[8.0, 15.0], [12.0, 15.0], [12.0, 20.0]])
    positions, info = run_agent(env, WaypointAgent(short), seed=0)
    assert not info["reached_goal"] and info["steps"] == 5
    np.testing.assert_allclose(positions[-1], [12.0, 20.0], atol=1e-4)


def test_waypoint_agent_is_blocked_by_a_wall_crossing_path():
    env = make(SEMI)
    through = np.array([[8.0, 15.0], [30.0, 50.0]])  # leaves the semicircle through its wall
    positions, info = run_agent(env, WaypointAgent(through), seed=0, max_steps=40)
    assert info["blocked"] > 0 and not info["reached_goal"]
    assert np.linalg.norm(positions - CENTRE, axis=1).max() < 26.4


def test_direct_construction_without_registration():
    env = WorldEnv("sinusoid:h=0.5,w=0.5,theta0=0")
    positions, info = run_agent(env, WaypointAgent(expert_demo(env.world)), seed=1)
    assert info["reached_goal"] and info["blocked"] == 0
