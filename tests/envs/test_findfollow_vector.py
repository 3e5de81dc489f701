"""FindFollowVectorEnv: the batch reproduces N single envs bit for bit, with NEXT_STEP autoreset."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import msviper_gym  # noqa: F401
from msviper_gym.envs.findfollow import (
    FindFollowVectorEnv,
    make_findfollow_env,
    make_findfollow_vector_env,
)
from msviper_gym.errors import MsviperError

ENV_ID = "MSViper/FindFollow-v0"


def run_singles(envs: list[gym.Env], seed: int, actions: np.ndarray, scenarios: list[str]):
    """Step single envs the way a NEXT_STEP vector env does; return the trace."""
    obs = [env.reset(seed=seed + i, options={"scenario": scenarios[i]})[0] for i, env in enumerate(envs)]
    trace = [(obs, None)]
    done = [False] * len(envs)
    for step_actions in actions:
        obs, rows = [], []
        for i, env in enumerate(envs):
            if done[i]:
                o, info = env.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, info = env.step(int(step_actions[i]))
            obs.append(o)
            rows.append((r, te, tr, info["target_distance"], info["following_share"],
                         info["goal_source"], info["is_success"]))
            done[i] = te or tr
        trace.append((obs, rows))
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
    n, seed, steps = 6, 70, 250
    scenarios = ["exit", "find", "follow", "follow", "find", "exit"]
    actions = np.random.default_rng(1).integers(0, 15, size=(steps, n))
    trace = run_singles([make_findfollow_env(observation) for _ in range(n)], seed, actions, scenarios)
    venv = make_findfollow_vector_env(n, observation)
    obs, _ = venv.reset(seed=seed, options={"scenario": scenarios})
    assert_same(obs, stack(trace[0][0]))
    ended = 0
    for t in range(steps):
        obs, reward, terminated, truncated, info = venv.step(actions[t])
        s_obs, rows = trace[t + 1]
        assert_same(obs, stack(s_obs))
        r, te, tr, dist, share, source, success = (list(c) for c in zip(*rows, strict=True))
        np.testing.assert_array_equal(reward, r)
        np.testing.assert_array_equal(terminated, te)
        np.testing.assert_array_equal(truncated, tr)
        np.testing.assert_array_equal(info["target_distance"], dist)
        np.testing.assert_array_equal(info["following_share"], share)
        np.testing.assert_array_equal(info["is_success"], success)
        assert list(info["goal_source"]) == source
        ended += int(terminated.sum() + truncated.sum())
    assert ended >= 5  # the comparison went through several autoresets


def test_make_vec_uses_the_batched_entry_point() -> None:
    venv = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, FindFollowVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.single_observation_space.shape == (213,)
    assert venv.observation_space.shape == (4, 213)
    assert venv.unwrapped.sim.step_cap == 900
    obs, info = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    assert list(info["scenario"]) == ["follow"] * 4 and info["_following_share"].all()
    raw = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                       observation="raw", scenario="exit")
    obs, info = raw.reset(seed=0)
    assert obs["scan"].shape == (2, 512) and list(info["goal_source"]) == ["exit", "exit"]


def test_batched_entry_point_agrees_with_gymnasium_sync_mode() -> None:
    kwargs = {"num_envs": 3, "scenario": "find"}
    sync = gym.make_vec(ENV_ID, vectorization_mode="sync", **kwargs)
    ours = gym.make_vec(ENV_ID, vectorization_mode="vector_entry_point", **kwargs)
    a, _ = sync.reset(seed=3)
    b, _ = ours.reset(seed=3)
    np.testing.assert_array_equal(a, b)
    for step_actions in np.random.default_rng(5).integers(0, 15, size=(120, 3)):
        a, ra, ta, ua, _ = sync.step(step_actions)
        b, rb, tb, ub, _ = ours.step(step_actions)
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(ta | ua, tb | ub)


def test_next_step_autoreset_and_errors() -> None:
    venv = FindFollowVectorEnv(2, "follow", max_episode_steps=3)
    with pytest.raises(gym.error.ResetNeeded):
        venv.step(np.array([0, 0]))
    venv.reset(seed=0)
    for _ in range(2):
        _, _, _, truncated, _ = venv.step(np.array([3, 3]))
        assert not truncated.any()
    _, _, terminated, truncated, info = venv.step(np.array([3, 3]))
    assert truncated.all() and not terminated.any() and info["timeout"].all()
    obs, reward, terminated, truncated, info = venv.step(np.array([2, 2]))  # a reset
    assert reward.tolist() == [0.0, 0.0] and obs["prev_action"].tolist() == [3, 3]
    assert info["following_share"].tolist() == [0.0, 0.0]
    with pytest.raises(MsviperError, match=r"env 1: action 15 is out of range"):
        venv.step(np.array([0, 15]))
    with pytest.raises(MsviperError, match="Did you mean 'find'"):
        venv.reset(options={"scenario": "fnd"})
    with pytest.raises(MsviperError, match="num_envs must be an int >= 1"):
        FindFollowVectorEnv(0)


def test_vector_render() -> None:
    venv = FindFollowVectorEnv(2, render_mode="rgb_array", render_size=64)
    venv.reset(seed=0)
    frames = venv.render()
    assert len(frames) == 2 and frames[0].shape == (64, 64, 3)
    venv.close()
