"""IndoorVectorEnv: the batch reproduces N single envs bit for bit, with NEXT_STEP autoreset."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import msviper_gym  # noqa: F401
from msviper_gym.envs.indoor import IndoorVectorEnv, make_indoor_env, make_indoor_vector_env
from msviper_gym.errors import MsviperError

ENV_ID = "MSViper/Indoor-v0"


def run_singles(envs: list[gym.Env], seed: int, actions: np.ndarray,
                scenarios: list[str] | None = None):
    """Step single envs the way a NEXT_STEP vector env does; return the stacked trace."""
    n = len(envs)
    obs = []
    for i, env in enumerate(envs):
        options = {"scenario": scenarios[i]} if scenarios else None
        obs.append(env.reset(seed=seed + i, options=options)[0])
    trace = [obs]
    done = [False] * n
    for step_actions in actions:
        obs, rewards, terms, truncs = [], [], [], []
        for i, env in enumerate(envs):
            if done[i]:
                o, _ = env.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, _ = env.step(int(step_actions[i]))
            obs.append(o)
            rewards.append(r)
            terms.append(te)
            truncs.append(tr)
            done[i] = te or tr
        trace.append((obs, np.array(rewards), np.array(terms), np.array(truncs)))
    return trace


def stack(obs_list):
    if isinstance(obs_list[0], dict):
        return {k: np.stack([o[k] for o in obs_list]) for k in obs_list[0]}
    return np.stack(obs_list)


def assert_same(a, b) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    else:
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("observation", ["raw", "features"])
def test_batch_equals_single_envs_bit_for_bit(observation: str) -> None:
    n, seed, steps = 6, 40, 300
    scenarios = ["pedestrians", "crowd", "static", "empty", "blockade", "doorway"]
    kwargs = {"lidar_noise_std": 0.01, "lidar_dropout": 0.02}
    actions = np.random.default_rng(1).integers(0, 15, size=(steps, n))
    singles = [make_indoor_env(observation, **kwargs) for _ in range(n)]
    trace = run_singles(singles, seed, actions, scenarios)
    venv = make_indoor_vector_env(n, observation, **kwargs)
    obs, _ = venv.reset(seed=seed, options={"scenario": scenarios})
    assert_same(obs, stack(trace[0]))
    ended = 0
    for t in range(steps):
        obs, reward, terminated, truncated, _ = venv.step(actions[t])
        s_obs, s_rew, s_term, s_trunc = trace[t + 1]
        assert_same(obs, stack(s_obs))
        np.testing.assert_array_equal(reward, s_rew)
        np.testing.assert_array_equal(terminated, s_term)
        np.testing.assert_array_equal(truncated, s_trunc)
        ended += int(terminated.sum() + truncated.sum())
    assert ended >= 5  # the comparison went through several autoresets


def test_make_vec_uses_the_batched_entry_point() -> None:
    venv = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, IndoorVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.single_observation_space.shape == (213,)
    assert venv.observation_space.shape == (4, 213)
    assert venv.single_action_space == gym.spaces.Discrete(15)
    assert venv.unwrapped.sim.step_cap == 800  # the registry's horizon reaches the batch too
    obs, info = venv.reset(seed=0)
    assert obs.shape == (4, 213) and obs.dtype == np.float32
    assert venv.observation_space.contains(obs)
    raw = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point",
                       observation="raw", scenario="crowd")
    obs, info = raw.reset(seed=0)
    assert obs["scan"].shape == (3, 512) and obs["prev_action"].tolist() == [3, 3, 3]
    assert list(info["scenario"]) == ["crowd"] * 3


def test_vector_features_match_gym_make_singles() -> None:
    n, seed = 3, 9
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point")
    singles = [gym.make(ENV_ID) for _ in range(n)]
    actions = np.random.default_rng(2).integers(0, 15, size=(120, n))
    trace = run_singles(singles, seed, actions)
    obs, _ = venv.reset(seed=seed)
    np.testing.assert_array_equal(obs, np.stack(trace[0]))
    for t in range(120):
        obs, reward, *_ = venv.step(actions[t])
        np.testing.assert_array_equal(obs, np.stack(trace[t + 1][0]))
        np.testing.assert_array_equal(reward, trace[t + 1][1])


def test_next_step_autoreset_semantics() -> None:
    venv = IndoorVectorEnv(2, "empty", max_episode_steps=3)
    venv.reset(seed=0)
    for _ in range(2):
        _, _, _, truncated, _ = venv.step(np.array([3, 3]))
        assert not truncated.any()
    _, reward, terminated, truncated, info = venv.step(np.array([3, 3]))
    assert truncated.all() and not terminated.any() and info["timeout"].all()
    obs, reward, terminated, truncated, info = venv.step(np.array([2, 2]))  # actions ignored
    assert reward.tolist() == [0.0, 0.0] and not (terminated.any() or truncated.any())
    assert obs["prev_action"].tolist() == [3, 3]
    assert info["path_length"].tolist() == [0.0, 0.0] and not info["timeout"].any()


def test_info_is_in_vector_format() -> None:
    venv = IndoorVectorEnv(3)
    _, info = venv.reset(seed=0)
    for key in ("is_success", "collision", "timeout", "path_length", "min_ped_distance",
                "executed_velocity", "stopped", "scenario"):
        assert info[key].shape[0] == 3 and info[f"_{key}"].all()
    assert info["executed_velocity"].shape == (3, 2)
    *_, info = venv.step(np.array([2, 2, 2]))
    np.testing.assert_allclose(info["executed_velocity"][:, 0], 0.5)


def test_reset_mask_seeds_and_scenarios() -> None:
    venv = IndoorVectorEnv(3, "static")
    obs, _ = venv.reset(seed=[5, None, 7])
    single, _ = make_indoor_env("raw", scenario="static").reset(seed=7)
    np.testing.assert_array_equal(obs["scan"][2], single["scan"])
    for _ in range(3):
        venv.step(np.array([2, 2, 2]))
    before = {k: v.copy() for k, v in venv._obs().items()}
    mask = np.array([False, True, False])
    obs, _ = venv.reset(seed=[None, 11, None], options={"reset_mask": mask, "scenario": "crowd"})
    np.testing.assert_array_equal(obs["scan"][[0, 2]], before["scan"][[0, 2]])
    assert venv.scenario_names == ["static", "crowd", "static"]
    single, _ = make_indoor_env("raw", scenario="crowd").reset(seed=11)
    np.testing.assert_array_equal(obs["scan"][1], single["scan"])
    venv.reset(options={"scenario": ["empty", None, "doorway"]})
    assert venv.scenario_names == ["empty", "crowd", "doorway"]


def test_vector_argument_errors() -> None:
    venv = IndoorVectorEnv(2)
    with pytest.raises(gym.error.ResetNeeded):
        venv.step(np.array([0, 0]))
    with pytest.raises(MsviperError, match="num_envs=2 entries"):
        venv.reset(seed=[1, 2, 3])
    with pytest.raises(MsviperError, match="bool array of shape"):
        venv.reset(options={"reset_mask": np.array([1, 0])})
    with pytest.raises(MsviperError, match="list of num_envs=2 names"):
        venv.reset(options={"scenario": ["empty"]})
    with pytest.raises(MsviperError, match="Did you mean 'crowd'"):
        venv.reset(options={"scenario": "crwd"})
    with pytest.raises(MsviperError, match="num_envs must be an int >= 1"):
        IndoorVectorEnv(0)
    venv.reset(seed=0)
    with pytest.raises(MsviperError, match=r"env 1: action 15 is out of range.*'expanded' action"):
        venv.step(np.array([0, 15]))


def test_vector_render_and_close() -> None:
    venv = IndoorVectorEnv(2, render_mode="rgb_array", render_size=64)
    venv.reset(seed=0)
    frames = venv.render()
    assert len(frames) == 2 and frames[0].shape == (64, 64, 3)
    venv.close()


def test_batched_entry_point_agrees_with_gymnasium_sync_mode() -> None:
    kwargs = {"num_envs": 3, "scenario": "crowd"}
    sync = gym.make_vec(ENV_ID, vectorization_mode="sync", **kwargs)
    ours = gym.make_vec(ENV_ID, vectorization_mode="vector_entry_point", **kwargs)
    a, _ = sync.reset(seed=3)
    b, _ = ours.reset(seed=3)
    np.testing.assert_array_equal(a, b)
    actions = np.random.default_rng(5).integers(0, 15, size=(150, 3))
    for step_actions in actions:
        a, ra, ta, ua, _ = sync.step(step_actions)
        b, rb, tb, ub, _ = ours.step(step_actions)
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(ta | ua, tb | ub)
