"""FindFollowEnv: Gymnasium/SB3 conformance, the detector, the goal rule, per-stage rewards,
episode ends, pauses and the info keys."""

from __future__ import annotations

import dataclasses
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import msviper_gym  # noqa: F401  (registers the ids)
from msviper_gym.envs.findfollow import (
    FindFollowEnv,
    ScenarioSet,
    WarehouseLayout,
    load_scenarios,
    make_findfollow_env,
)
from msviper_gym.envs.findfollow.sim import F_GOAL_X, F_GOAL_Y, I_LOST, I_PAUSED
from msviper_gym.envs.indoor import WorldLayout, make_indoor_env

ENV_ID = "MSViper/FindFollow-v0"
STAGES = ["exit", "find", "follow"]
FORWARD, STOP, TURN_LEFT = 2, 3, 5
INFO_KEYS = {"is_success", "collision", "timeout", "lost", "target_visible", "target_distance",
             "following", "following_share", "goal_source", "goal_distance", "exited",
             "path_length", "min_ped_distance", "executed_velocity", "stopped", "scenario"}


def scene(robot=(2.0, 5.0, 0.0), person=(5.0, 5.0), speed=0.0, boxes=(), workers=(),
          rooms=None, waypoints=None) -> WarehouseLayout:
    """A hand-built 12 x 10 m warehouse: one person (pedestrian 0), optional boxes and workers."""
    people = [{"pos": person, "radius": 0.25, "speed": speed,
               "waypoints": waypoints or [person, (person[0] + 3.0, person[1])]}]
    people += [{"pos": w, "radius": 0.25} for w in workers]
    world = WorldLayout.build(room=(12.0, 10.0), robot=robot, goal=(11.0, 5.0), boxes=boxes,
                              pedestrians=people)
    return WarehouseLayout.build(world, rooms=rooms)


def start(stage: str, layout: WarehouseLayout, **kwargs) -> tuple[FindFollowEnv, dict, dict]:
    env = FindFollowEnv(stage, **kwargs)
    obs, info = env.reset(seed=0, options={"layout": layout})
    return env, obs, info


@pytest.mark.parametrize("stage", STAGES)
@pytest.mark.parametrize("observation", ["raw", "features"])
def test_gymnasium_and_sb3_checkers_pass(stage: str, observation: str) -> None:
    env = make_findfollow_env(observation, scenario=stage)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version")
        gym_check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)


def test_checker_passes_with_rendering() -> None:
    env = gym.make(ENV_ID, observation="raw", render_mode="rgb_array", render_size=96)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)


def test_same_213_features_and_layout_as_indoor() -> None:
    env = gym.make(ENV_ID)
    indoor = make_indoor_env()
    assert env.observation_space.shape == (213,) and env.spec.max_episode_steps == 900
    assert env.unwrapped.scenario == "follow"
    layout = env.get_wrapper_attr("feature_layout")
    assert [(f.name, f.group) for f in layout] == [(f.name, f.group) for f in indoor.feature_layout]
    assert env.action_space == indoor.action_space
    obs, info = env.reset(seed=0)
    assert obs.shape == (213,) and obs.dtype == np.float32
    assert set(info) == INFO_KEYS
    raw = gym.make(ENV_ID, observation="raw").observation_space
    assert set(raw) == {"scan", "goal", "prev_action"} and raw["scan"].shape == (512,)
    # the goal features are the raw goal (distance, angle)
    unwrapped = env.unwrapped
    np.testing.assert_array_equal(obs[210:212], unwrapped.sim.goal_obs[0])


def test_detector_sees_in_range_in_view_and_unoccluded() -> None:
    _, obs, info = start("follow", scene())
    assert info["target_visible"] and info["goal_source"] == "seen"
    assert obs["goal"][0] == pytest.approx(3.0) and obs["goal"][1] == pytest.approx(0.0)
    assert info["target_distance"] == pytest.approx(3.0)
    # a box between robot and person hides them; a worker does not
    _, _, info = start("follow", scene(boxes=[((3.5, 5.0), (0.4, 1.0), 0.3)]))
    assert not info["target_visible"] and info["goal_source"] == "route"
    _, _, info = start("follow", scene(workers=[(3.5, 5.0)]))
    assert info["target_visible"]
    # out of the field of view (behind), and out of range
    _, _, info = start("follow", scene(robot=(2.0, 5.0, math.pi)))
    assert not info["target_visible"] and info["target_distance"] == pytest.approx(3.0)
    _, _, info = start("follow", scene(robot=(2.0, 5.0, 1.0)))  # 57 deg off: still in view
    assert info["target_visible"]
    _, _, info = start("follow", scene(robot=(2.0, 5.0, 1.1)))  # 63 deg off: outside ±60
    assert not info["target_visible"]
    _, _, info = start("follow", scene(person=(8.5, 5.0)))  # 6.5 m > 6 m range
    assert not info["target_visible"]


def test_goal_rule_remembers_then_ages_out() -> None:
    env, obs, info = start("find", scene(rooms=[[0.0, 0.0, 12.0, 10.0]], person=(8.0, 5.0)))
    assert info["goal_source"] == "seen"
    sources = []
    for t in range(45):  # turn away (1.5 rad), then wait: the last-seen position stays 3 s
        obs, _, terminated, _, info = env.step(TURN_LEFT if t < 10 else STOP)
        assert not terminated
        sources.append(info["goal_source"])
        if info["goal_source"] == "last_seen":
            assert obs["goal"][0] == pytest.approx(6.0, abs=1e-5)  # (8, 5) from (2, 5)
    first = sources.index("last_seen")
    assert sources[first:first + 30] == ["last_seen"] * 30
    # then, still in the start room: the exit point
    assert sources[first + 30] == "exit"
    np.testing.assert_allclose(env.sim.fs[0, F_GOAL_X : F_GOAL_Y + 1], env.layout.exit_goal)


def test_exit_stage_success_and_progress() -> None:
    layout = scene(robot=(5.6, 5.0, 0.0), person=(1.0, 1.0), rooms=[[0.0, 0.0, 6.0, 10.0]])
    env, _, info = start("exit", layout)
    assert info["goal_source"] == "exit" and not info["exited"]
    rewards = []
    for _ in range(40):
        _, reward, terminated, _, info = env.step(FORWARD)
        rewards.append(reward)
        if terminated:
            break
    assert terminated and info["is_success"] and info["exited"] and not info["collision"]
    assert rewards[-1] == 20.0
    # every other step: 0.2 x the metres gained toward the exit point (0.05 m per step)
    assert rewards[0] == pytest.approx(0.2 * 0.05, abs=1e-9)
    assert env.world.robot[0] > 6.0 + 0.4  # the robot centre is exit_depth beyond the wall


def test_find_stage_success_and_exit_bonus() -> None:
    env, _, info = start("find", scene(rooms=[[0.0, 0.0, 12.0, 10.0]], person=(4.5, 5.0)))
    _, reward, terminated, _, info = env.step(STOP)
    assert terminated and info["is_success"] and reward == 20.0
    # leaving the start room without seeing the person pays the bonus once
    layout = scene(robot=(6.2, 5.0, 0.0), person=(1.0, 5.0), rooms=[[0.0, 0.0, 6.0, 10.0]])
    env, _, info = start("find", layout)
    assert info["goal_source"] == "exit"
    paid = []
    for _ in range(10):
        _, reward, terminated, _, info = env.step(FORWARD)
        paid.append(reward)
    assert paid.count(5.0) == 1 and info["exited"] and info["goal_source"] == "route"


def test_collision_ends_every_stage() -> None:
    for stage in STAGES:
        env, _, _ = start(stage, scene(robot=(0.24, 5.0, math.pi), person=(4.0, 5.0)))
        _, reward, terminated, truncated, info = env.step(FORWARD)  # 0.05 m: into the wall
        assert terminated and not truncated and info["collision"] and reward == -20.0
        assert not info["is_success"]


def test_follow_rewards_band_too_close_and_lost() -> None:
    env, _, info = start("follow", scene(robot=(3.8, 5.0, 0.0)))  # 1.2 m behind a standing person
    _, reward, _, _, info = env.step(STOP)
    assert info["following"] and reward == 0.5
    env, _, _ = start("follow", scene(robot=(4.4, 5.0, 0.0)))  # 0.6 m: too close
    _, reward, terminated, _, info = env.step(STOP)
    assert not terminated and not info["following"] and reward == -0.2
    env, _, _ = start("follow", scene(boxes=[((3.5, 5.0), (0.4, 1.0), 0.0)]))  # never in view
    _, reward, terminated, _, info = env.step(STOP)
    assert terminated and info["lost"] and reward == -10.0 and not info["is_success"]


@pytest.mark.parametrize(("robot_x", "success"), [(3.8, True), (2.5, False)])
def test_follow_success_is_the_following_share_at_the_time_limit(robot_x: float, success: bool) -> None:
    env, _, _ = start("follow", scene(robot=(robot_x, 5.0, 0.0)), max_episode_steps=20)
    flags = []
    for _ in range(20):
        _, _, terminated, truncated, info = env.step(STOP)
        flags.append(info["following"])
    assert truncated and not terminated
    assert info["following_share"] == pytest.approx(np.mean(flags))
    assert info["is_success"] is success


def test_following_share_over_a_random_episode() -> None:
    env = FindFollowEnv("follow")
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    flags = []
    while True:
        _, _, terminated, truncated, info = env.step(int(rng.integers(15)))
        flags.append(info["following"])
        assert info["following_share"] == pytest.approx(np.mean(flags))
        if terminated or truncated:
            break


def test_the_person_pauses_and_walks_on() -> None:
    base = load_scenarios()
    follow = base.get("follow")
    quick = dataclasses.replace(
        follow, target=dataclasses.replace(follow.target, pause_interval=2.0, pause_duration=(1.0, 1.0))
    )
    scenarios = ScenarioSet(scenarios={"follow": quick}, robot=base.robot, lidar=base.lidar,
                            social_force=base.social_force)
    env = FindFollowEnv("follow", scenario_file=scenarios)
    env.reset(seed=1)
    route = env.layout.route.copy()
    speed = env.world.ped_speed[0]
    paused, walked_after = [], False
    for _ in range(200):
        env.step(STOP)
        is_paused = bool(env.sim.ints[0, I_PAUSED])
        paused.append(is_paused)
        if is_paused:
            assert env.sim.world.ped_speed[0, 0] == 0.0
        elif any(paused):
            walked_after = True
            assert env.sim.world.ped_speed[0, 0] == speed
            np.testing.assert_array_equal(env.sim.world.ped_waypoints[0, 0, : len(route)], route)
        if env.sim.ints[0, I_LOST] or env.sim.world.collided[0]:
            break
    assert any(paused) and walked_after


def test_same_seed_same_episode_bit_for_bit() -> None:
    for stage in STAGES:
        runs = []
        for _ in range(2):
            env = make_findfollow_env("features", scenario=stage)
            obs, _ = env.reset(seed=11)
            rng = np.random.default_rng(0)
            trace = [obs]
            for _ in range(120):
                obs, reward, terminated, truncated, info = env.step(int(rng.integers(15)))
                trace += [obs, np.float64(reward), terminated, truncated, info["target_distance"]]
                if terminated or truncated:
                    obs, _ = env.reset()
                    trace.append(obs)
            runs.append(trace)
        for a, b in zip(*runs, strict=True):
            np.testing.assert_array_equal(a, b)


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="render_mode"):
        FindFollowEnv(render_mode="rgb")
    env = FindFollowEnv()
    with pytest.raises(gym.error.ResetNeeded):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"out of range; expected an integer action id in 0\.\.14"):
        env.step(15)
    with pytest.raises(TypeError, match="WarehouseLayout"):
        env.reset(options={"layout": "x"})
    with pytest.raises(KeyError, match="Did you mean 'layout'"):
        env.reset(options={"layot": None})
