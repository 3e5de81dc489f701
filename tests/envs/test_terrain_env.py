"""MSViper/Terrain-v0: the Gymnasium contract, the state's layout, info, rewards and endings."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import msviper_gym  # noqa: F401  (registers the ids)
from msviper_gym.actions import EXPANDED_ACTIONS
from msviper_gym.envs.terrain import (
    TerrainActionError,
    TerrainEnv,
    TerrainOptionsError,
    load_scenarios,
)
from msviper_gym.errors import UnknownOptionError
from msviper_gym.metrics import vibration_features, vibration_of_states, vibration_series
from msviper_gym.registration import env_record, scenario_set

ENV_ID = "MSViper/Terrain-v0"
SCENARIOS = ["flat", "slopes", "bumps", "rough", "washboard"]
FLAGS = ("is_success", "flipped", "stuck", "off_terrain", "physics_fault", "timeout")


@pytest.fixture
def env():
    env = TerrainEnv("flat")
    yield env
    env.close()


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_gymnasium_and_sb3_checkers_pass(scenario: str) -> None:
    env = TerrainEnv(scenario)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)
    env.close()


def test_checker_passes_with_rendering_through_gym_make() -> None:
    env = gym.make(ENV_ID, render_mode="rgb_array", render_size=64)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)
    env.close()


def test_registered_with_its_scenario_file() -> None:
    record = env_record(ENV_ID)
    assert record.scenario_file == "terrain.toml" and record.default_scenario == "rough"
    assert scenario_set(ENV_ID).curriculum == ("flat", "slopes", "bumps", "rough")
    env = gym.make(ENV_ID)
    assert env.unwrapped.scenario == "rough"
    assert env.unwrapped.scenarios.source.endswith("terrain.toml")
    assert env.spec.max_episode_steps == 400 == load_scenarios().max_episode_steps()
    env.close()


def test_layout_names_the_vibration_space_for_the_detectors(env: TerrainEnv) -> None:
    layout = env.feature_layout
    assert len(layout) == env.observation_space.shape[0] == 63
    assert layout.groups == ("goal", "prev_action", "imu", "attitude", "elevation")
    assert layout.names[:5] == ("goal_distance", "goal_angle", "prev_action", "roll_rate", "pitch_rate")
    feats = vibration_features(layout)
    assert feats.lags.tolist() == [0, 0, 1, 1, 2, 2, 3, 3]
    assert feats.quantities == ("roll", "pitch") * 4
    assert layout.grid_shape("elevation") == (1, 5, 10)
    assert layout.ring_edges("elevation") == (0.0, 0.5, 1.0, 1.5, 2.0, 3.0)
    assert math.isclose(layout.sector_edges("elevation")[0], -2 * math.pi / 3)


def test_info_vibration_is_the_metric_of_the_observation(env: TerrainEnv) -> None:
    env = TerrainEnv("washboard")
    feats = vibration_features(env.feature_layout)
    obs, info = env.reset(seed=4)
    rolls, pitches, vib = [info["roll_rate"]], [info["pitch_rate"]], [info["vibration"]]
    assert math.isclose(info["vibration"], float(vibration_of_states(obs, feats)[0]), rel_tol=1e-5, abs_tol=1e-6)
    for _ in range(40):
        obs, _, terminated, truncated, info = env.step(2)
        assert set(FLAGS) | {"vibration", "roll_rate", "pitch_rate", "executed_velocity"} <= set(info)
        assert math.isclose(info["vibration"], float(vibration_of_states(obs, feats)[0]), rel_tol=1e-5, abs_tol=1e-6)
        rolls.append(info["roll_rate"])
        pitches.append(info["pitch_rate"])
        vib.append(info["vibration"])
        assert not (terminated or truncated)
    # the reset observation has no earlier lags: the series' "terms that exist"
    np.testing.assert_allclose(vib, vibration_series(rolls, pitches), rtol=1e-9, atol=1e-12)
    assert max(vib) > 0.2  # the washboard shakes the robot
    env.close()


def test_resets_are_deterministic_and_independent_of_history(env: TerrainEnv) -> None:
    def run(seed: int) -> list[np.ndarray]:
        obs, _ = env.reset(seed=seed)
        return [obs] + [env.step(a)[0] for a in (2, 2, 4, 0, 9)]

    first = run(11)
    env.reset(seed=2)
    for _ in range(15):
        env.step(5)
    again = run(11)
    other = TerrainEnv("flat")
    other.reset(seed=11)
    fresh = [other.reset(seed=11)[0]] + [other.step(a)[0] for a in (2, 2, 4, 0, 9)]
    other.close()
    for a, b, c in zip(first, again, fresh, strict=True):
        assert np.array_equal(a, b) and np.array_equal(a, c)


def test_differential_drive_executes_the_expanded_actions(env: TerrainEnv) -> None:
    table = EXPANDED_ACTIONS
    assert env.action_space.n == 15 and env.action_table is table
    measured = {}
    for action in (2, 6, 5, 1, 8, 7, 10, 3):
        env.reset(seed=0)
        executed = []
        for _ in range(25):
            _, _, terminated, _, info = env.step(action)
            executed.append(info["executed_velocity"])
            assert not terminated
        measured[action] = np.mean(executed[10:], axis=0)  # (v, ω) once at speed
    assert measured[2][0] == pytest.approx(1.0, abs=0.06)  # full speed ahead: 1.0 m/s
    assert measured[6][0] == pytest.approx(0.4, abs=0.04)  # slow
    assert np.abs(measured[3]).max() < 0.02  # stop
    assert measured[5][1] == pytest.approx(1.0, abs=0.3)  # spin left at 1 rad/s
    assert measured[1][1] == pytest.approx(-1.0, abs=0.3)  # spin right
    assert 0.15 < measured[8][1] < 0.65 and -0.65 < measured[7][1] < -0.15  # gentle spins
    assert abs(measured[5][0]) < 0.1 and measured[10][0] > 0.8 and measured[10][1] > 0.15


def test_goal_reached_ends_with_the_goal_reward(env: TerrainEnv) -> None:
    obs, info = env.reset(seed=1)
    rewards = []
    for _ in range(200):
        angle = obs[1]
        action = 2 if abs(angle) < 0.1 else (10 if angle > 0 else 9)
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(reward)
        if terminated or truncated:
            break
    assert info["is_success"] and terminated and not truncated
    assert rewards[-1] > 19.0
    start = load_scenarios().get("flat").goal_distance
    assert start[0] <= info["path_length"] + 0.5


def test_flipped_robot_ends_the_episode(env: TerrainEnv) -> None:
    env.reset(seed=0)
    world = env.world
    c = world.client
    pos = world.state().position
    c.resetBasePositionAndOrientation(world.robot, [pos[0], pos[1], pos[2] + 0.6], c.getQuaternionFromEuler([math.pi, 0, 0]))
    terminated = False
    for _ in range(20):
        obs, reward, terminated, _, info = env.step(3)
        if terminated:
            break
    assert terminated and info["flipped"] and reward < -19.0
    assert np.all(np.isfinite(obs))


def test_stuck_robot_ends_the_episode() -> None:
    import dataclasses

    s = load_scenarios()
    weak = dataclasses.replace(s, robot=dataclasses.replace(s.robot, max_wheel_torque=0.01))
    env = TerrainEnv("flat", scenario_file=weak)
    env.reset(seed=0)
    steps = 0
    while True:
        _, reward, terminated, truncated, info = env.step(2)
        steps += 1
        if terminated or truncated:
            break
    assert info["stuck"] and terminated and steps == 50  # 5 s of driving that moved < 0.2 m
    assert reward < -9.0
    env.close()


def test_stopping_is_not_being_stuck(env: TerrainEnv) -> None:
    env.reset(seed=0)
    for _ in range(80):
        _, _, terminated, _, info = env.step(3)
        assert not terminated, info


def test_off_terrain_and_timeout() -> None:
    env = TerrainEnv("flat", max_episode_steps=30)
    env.reset(seed=0)
    for _ in range(30):
        _, _, terminated, truncated, info = env.step(5)
        assert not terminated
    assert truncated and info["timeout"]
    env.close()


@pytest.mark.parametrize("velocity", [[float("nan"), 0.0, 0.0], [0.0, 0.0, 500.0]])
def test_broken_physics_ends_the_episode_with_a_flag_never_nan(env: TerrainEnv, velocity: list[float]) -> None:
    obs0, _ = env.reset(seed=0)
    linear, angular = (velocity, [0, 0, 0]) if velocity[2] == 0.0 else ([0, 0, 0], velocity)
    env.world.client.resetBaseVelocity(env.world.robot, linear, angular)
    with pytest.warns(UserWarning, match="physics broke"):
        obs, reward, terminated, _, info = env.step(2)
    assert terminated and info["physics_fault"] and reward == 0.0
    assert np.array_equal(obs, obs0) and np.all(np.isfinite(obs))
    assert all(np.all(np.isfinite(v)) for v in info.values() if isinstance(v, float | np.ndarray))
    with pytest.raises(gym.error.ResetNeeded):
        env.step(2)
    obs, _ = env.reset(seed=0)  # the next episode runs normally
    assert np.array_equal(obs, obs0)
    assert not env.step(2)[2]


@pytest.mark.parametrize("bad", [2.0, "2", None, True, 15, -1, np.array([1, 2])])
def test_bad_actions_are_refused(env: TerrainEnv, bad) -> None:
    env.reset(seed=0)
    with pytest.raises(TerrainActionError, match=r"0\.\.14"):
        env.step(bad)


def test_bad_arguments_and_options(env: TerrainEnv) -> None:
    with pytest.raises(UnknownOptionError, match="Did you mean 'scenario'"):
        env.reset(options={"scenaro": "flat"})
    with pytest.raises(TerrainOptionsError, match="must be a dict"):
        env.reset(options=["flat"])
    with pytest.raises(TerrainOptionsError, match="render_size"):
        TerrainEnv(render_size=4)
    with pytest.raises(ValueError, match="rgb_array"):
        TerrainEnv(render_mode="human")
    with pytest.raises(gym.error.ResetNeeded):
        TerrainEnv("flat").step(0)
    env.reset(options={"scenario": "bumps"})
    assert env.scenario == "bumps" and env.reset()[1]["scenario"] == "bumps"
