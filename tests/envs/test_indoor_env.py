"""IndoorEnv: Gymnasium/SB3 conformance, registration, rewards, episode ends, info, options."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import msviper_gym  # noqa: F401  (registers the ids)
from msviper_gym.actions import EXPANDED_ACTIONS, STANDARD_ACTIONS, UnknownActionSetError
from msviper_gym.envs.indoor import (
    IndoorEnv,
    UnknownObservationModeError,
    UnknownScenarioError,
    WorldLayout,
    load_scenarios,
    make_indoor_env,
)
from msviper_gym.errors import MsviperError

SCENARIOS = load_scenarios().names
ENV_ID = "MSViper/Indoor-v0"
INFO_KEYS = {"is_success", "collision", "timeout", "path_length", "min_ped_distance",
             "goal_distance", "executed_velocity", "stopped", "scenario"}


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("observation", ["raw", "features"])
def test_gymnasium_and_sb3_checkers_pass(scenario: str, observation: str) -> None:
    env = make_indoor_env(observation, scenario=scenario)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test ...
        # ... except Gymnasium's note that the features env is a wrapper (it is, by design)
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version")
        gym_check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)


def test_checker_passes_with_rendering() -> None:
    # through gym.make, so that the checker also tries the other render mode (human, headless)
    env = gym.make(ENV_ID, observation="raw", render_mode="rgb_array", render_size=96)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)


def test_gym_make_both_ways_gives_features_by_default() -> None:
    env = gym.make(ENV_ID)
    assert env.observation_space.shape == (213,)
    assert env.spec.max_episode_steps == 800
    assert env.unwrapped.scenario == "pedestrians"
    assert len(env.get_wrapper_attr("feature_layout")) == 213
    obs, _ = env.reset(seed=0)
    assert obs.shape == (213,) and obs.dtype == np.float32
    prefixed = gym.make(f"msviper_gym:{ENV_ID}", scenario="crowd")
    assert prefixed.unwrapped.scenario == "crowd"
    raw = gym.make(ENV_ID, observation="raw")
    assert isinstance(raw.observation_space, gym.spaces.Dict)
    assert set(raw.observation_space) == {"scan", "goal", "prev_action"}


def test_unknown_observation_mode_is_refused() -> None:
    with pytest.raises(UnknownObservationModeError, match="Did you mean 'raw'"):
        make_indoor_env("rwa")


def test_raw_observation_contract() -> None:
    env = IndoorEnv()
    space = env.observation_space
    assert space["scan"].shape == (512,) and space["scan"].dtype == np.float32
    assert space["scan"].high.max() == np.float32(4.0)
    assert space["goal"].low.tolist() == [0.0, np.float32(-np.pi)]
    assert space["prev_action"].n == 15
    assert env.lidar_spec.n_beams == 512
    assert env.action_table is EXPANDED_ACTIONS
    obs, info = env.reset(seed=1)
    assert obs["prev_action"] == 3  # neutral stop at reset
    assert space.contains(obs)
    assert set(info) == INFO_KEYS
    obs, *_ = env.step(9)
    assert obs["prev_action"] == 9


def test_goal_observation_is_polar_in_robot_frame() -> None:
    layout = WorldLayout.build(room=(10.0, 10.0), robot=(2.0, 2.0, math.pi / 2), goal=(5.0, 6.0))
    env = IndoorEnv("empty")
    obs, info = env.reset(seed=0, options={"layout": layout})
    dist, angle = obs["goal"]
    assert dist == pytest.approx(5.0, abs=1e-6)
    # goal bearing atan2(4, 3) in world, heading +90°: the goal is to the right (negative)
    assert angle == pytest.approx(math.atan2(4, 3) - math.pi / 2, abs=1e-6)
    assert info["goal_distance"] == pytest.approx(5.0)


def test_standard_action_set() -> None:
    env = make_indoor_env("raw", action_set="standard")
    assert env.action_space.n == 6 and env.unwrapped.action_table is STANDARD_ACTIONS
    with pytest.raises(UnknownActionSetError, match="Did you mean 'standard'"):
        IndoorEnv(action_set="standrd")
    env.reset(seed=0)
    with pytest.raises(MsviperError, match=r"action 7 is out of range.*0\.\.5 of the 'standard'"):
        env.step(7)


def test_same_seed_same_episode_bit_for_bit() -> None:
    for scenario in SCENARIOS:
        runs = []
        for _ in range(2):
            env = make_indoor_env("features", scenario=scenario, lidar_noise_std=0.02, lidar_dropout=0.05)
            obs, _ = env.reset(seed=123)
            rng = np.random.default_rng(0)
            trace = [obs]
            for _ in range(150):
                obs, reward, terminated, truncated, info = env.step(int(rng.integers(15)))
                trace += [obs, np.float64(reward), terminated, truncated, info["executed_velocity"]]
                if terminated or truncated:
                    obs, _ = env.reset()
                    trace.append(obs)
            runs.append(trace)
        assert len(runs[0]) == len(runs[1])
        for a, b in zip(*runs, strict=True):
            np.testing.assert_array_equal(a, b)


def test_different_seeds_give_different_worlds() -> None:
    env = IndoorEnv("static")
    a, _ = env.reset(seed=1)
    b, _ = env.reset(seed=2)
    assert not np.array_equal(a["scan"], b["scan"])


def test_progress_reward_and_goal_termination() -> None:
    layout = WorldLayout.build(room=(10.0, 10.0), robot=(2.0, 5.0, 0.0), goal=(3.0, 5.0))
    env = IndoorEnv("empty")
    env.reset(seed=0, options={"layout": layout})
    total, steps = 0.0, 0
    for _ in range(40):
        _, reward, terminated, truncated, info = env.step(2)  # 0.05 m toward the goal
        steps += 1
        if terminated:
            break
        assert reward == pytest.approx(0.2 * 0.05)
        assert not info["is_success"]
        total += reward
    # the goal radius is 0.3 m: reached when the distance drops below it (0.7 m travelled)
    assert steps == 15 and terminated and not truncated
    assert reward == 20.0 and info["is_success"] and not info["collision"]
    assert info["path_length"] == pytest.approx(0.75)
    assert total == pytest.approx(0.2 * 0.7)


def test_collision_terminates_with_penalty_and_wins_over_goal() -> None:
    # the goal lies behind a pillar: the step that reaches the goal radius also collides
    layout = WorldLayout.build(room=(10.0, 10.0), robot=(2.0, 5.0, 0.0), goal=(2.6, 5.0),
                               pillars=[(2.7, 5.0, 0.25)])
    env = IndoorEnv("empty")
    env.reset(seed=0, options={"layout": layout})
    for _ in range(10):
        _, reward, terminated, _, info = env.step(2)
        if terminated:
            break
    assert terminated and info["collision"] and not info["is_success"] and reward == -20.0


def test_time_limit_truncates_per_scenario() -> None:
    s = load_scenarios()
    env = gym.make(ENV_ID, scenario="empty", observation="raw")
    env.reset(seed=0, options={"layout": WorldLayout.build(room=(8.0, 8.0), robot=(4.0, 4.0, 0.0),
                                                          goal=(7.0, 7.0))})
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step(3)  # stand still
        steps += 1
        if terminated or truncated:
            break
    assert steps == s.get("empty").max_steps(s.robot.dt) == 400
    assert truncated and not terminated and info["timeout"]
    assert info["stopped"] and info["path_length"] == 0.0
    short = IndoorEnv("empty", max_episode_steps=5)
    short.reset(seed=0)
    flags = [short.step(3)[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]


def test_info_fields_track_motion() -> None:
    env = IndoorEnv("empty")
    env.reset(seed=0, options={"layout": WorldLayout.build(room=(8.0, 8.0), robot=(4.0, 4.0, 0.0),
                                                          goal=(7.0, 7.0))})
    *_, info = env.step(10)  # (1, 0.4): 0.5 m/s, 0.6 rad/s
    np.testing.assert_allclose(info["executed_velocity"], [0.5, 0.6])
    assert not info["stopped"] and info["scenario"] == "empty"
    *_, info = env.step(5)  # turn on the spot
    assert info["stopped"] and info["path_length"] == pytest.approx(0.05)


def test_scenario_option_switches_and_sticks() -> None:
    env = gym.make(ENV_ID)
    _, info = env.reset(seed=0, options={"scenario": "crowd"})
    assert info["scenario"] == "crowd" and env.unwrapped.world.n_pedestrians >= 17
    _, info = env.reset()
    assert info["scenario"] == "crowd"
    _, info = env.reset(options={"scenario": "empty"})
    assert info["scenario"] == "empty" and env.unwrapped.world.n_pedestrians == 0


def test_bad_reset_options_and_names() -> None:
    env = IndoorEnv()
    with pytest.raises(UnknownScenarioError, match=r"'blockad'.*expected one of.*Did you mean 'blockade'"):
        env.reset(options={"scenario": "blockad"})
    with pytest.raises(UnknownScenarioError, match="Did you mean 'doorway'"):
        IndoorEnv("doorwya")
    with pytest.raises(MsviperError, match=r"unknown reset option 'scenerio'.*Did you mean 'scenario'"):
        env.reset(options={"scenerio": "empty"})
    with pytest.raises(TypeError, match="WorldLayout"):
        env.reset(options={"layout": {"robot": (1, 1, 0)}})
    with pytest.raises(ValueError, match="render_mode"):
        IndoorEnv(render_mode="rgb")


def test_step_before_reset_is_an_error() -> None:
    with pytest.raises(gym.error.ResetNeeded):
        IndoorEnv().step(0)


def test_injected_layout_larger_than_capacity_grows_the_world() -> None:
    pillars = [(1.0 + 0.5 * k, 1.0, 0.1) for k in range(30)]
    peds = [{"pos": (1.0 + 0.5 * k, 8.0), "radius": 0.2, "speed": 0.5,
             "waypoints": [(1.0 + 0.5 * k, 8.0), (1.0 + 0.5 * k, 6.0), (2.0, 7.0), (3.0, 7.0),
                           (4.0, 7.0), (5.0, 7.0), (6.0, 7.0), (7.0, 7.0), (8.0, 7.0)]}
            for k in range(30)]
    layout = WorldLayout.build(room=(20.0, 10.0), robot=(10.0, 4.0, 0.0), goal=(15.0, 4.0),
                               pillars=pillars, pedestrians=peds)
    env = IndoorEnv("empty")
    obs, _ = env.reset(seed=0, options={"layout": layout})
    for _ in range(20):
        obs, *_ = env.step(3)
    assert env.world.n_pedestrians == 30 and env.world.circles.shape == (30, 3)
    assert np.isfinite(obs["scan"]).all()
