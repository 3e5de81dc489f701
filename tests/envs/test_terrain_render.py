"""The terrain env's rgb_array picture: heightmap, path, goal and robot."""

from __future__ import annotations

import numpy as np

from msviper_gym.envs.terrain import TerrainEnv


def test_rgb_array_shows_the_goal_robot_and_path() -> None:
    env = TerrainEnv("bumps", render_mode="rgb_array", render_size=160)
    blank = env.render()
    assert blank.shape == (160, 160, 3) and blank.dtype == np.uint8
    env.reset(seed=2)
    for _ in range(30):
        env.step(2)
    frame = env.render()
    assert frame.shape == (160, 160, 3) and frame.dtype == np.uint8
    red = (frame[..., 0] > 200) & (frame[..., 1] < 60) & (frame[..., 2] < 60)
    white = frame.min(axis=2) > 245
    dark = frame.max(axis=2) < 50
    assert red.sum() > 4 and white.sum() > 4 and dark.sum() > 4
    # the goal is drawn where it is: north up, x to the right
    rows, cols = np.nonzero(red)
    half = env.heightfield.half_size
    col = (env.goal[0] + half) / (2 * half) * 160
    row = (half - env.goal[1]) / (2 * half) * 160
    assert abs(cols.mean() - col) < 3 and abs(rows.mean() - row) < 3
    assert np.array_equal(frame, env.render())  # rendering does not step anything
    env.close()


def test_render_without_a_mode_warns_and_returns_none() -> None:
    import pytest

    env = TerrainEnv("flat")
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None
    env.close()
