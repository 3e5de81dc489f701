"""Rendering of the indoor env: an rgb_array raster drawn with numpy, and a headless window."""

from __future__ import annotations

import os

import numpy as np
import pytest

from msviper_gym.envs.indoor import IndoorEnv, WorldLayout

ROBOT_BLUE = (40, 90, 220)
WALKER = (235, 140, 40)
STANDING = (150, 90, 190)
GOAL_GREEN = (40, 170, 70)


def pixel(env: IndoorEnv, frame: np.ndarray, x: float, y: float) -> tuple[int, ...]:
    """Colour of the pixel at world point (x, y) (the renderer's own transform)."""
    size = frame.shape[0]
    w, h = env.world.room
    pad = 0.04 * size
    scale = (size - 2 * pad) / max(w, h)
    ox, oy = (size - scale * w) / 2, (size + scale * h) / 2
    return tuple(int(c) for c in frame[int(oy - scale * y), int(ox + scale * x)])


def scene() -> WorldLayout:
    return WorldLayout.build(
        room=(10.0, 10.0), robot=(2.0, 2.0, 0.5), goal=(8.0, 8.0),
        boxes=[((5.0, 2.0), (1.0, 1.0), 0.3)], pillars=[(2.0, 8.0, 0.4)],
        pedestrians=[{"pos": (6.0, 6.0), "radius": 0.3, "speed": 0.8,
                      "waypoints": [(6.0, 6.0), (6.0, 9.0)]},
                     {"pos": (8.0, 3.0), "radius": 0.3}],
    )


def test_rgb_array_draws_the_world() -> None:
    env = IndoorEnv("empty", render_mode="rgb_array", render_size=300, render_beams=False)
    env.reset(seed=0, options={"layout": scene()})
    frame = env.render()
    assert frame.shape == (300, 300, 3) and frame.dtype == np.uint8
    assert pixel(env, frame, 2.0 - 0.1, 2.0 + 0.05) == ROBOT_BLUE  # off its white heading tick
    assert pixel(env, frame, 6.0, 6.0) == WALKER
    assert pixel(env, frame, 8.0, 3.0) == STANDING
    assert pixel(env, frame, 5.0, 2.0) == (120, 120, 120)  # box interior is filled
    assert pixel(env, frame, 2.0, 8.0) == (120, 120, 120)  # pillar
    assert pixel(env, frame, 4.0, 6.0) == (238, 238, 232)  # floor
    goal = pixel(env, frame, 8.0, 8.0)
    assert goal[1] > goal[0] and goal[1] > goal[2]  # tinted green


def test_beams_and_grid_overlay_change_the_frame() -> None:
    plain = IndoorEnv("empty", render_mode="rgb_array", render_size=200, render_beams=False)
    fancy = IndoorEnv("empty", render_mode="rgb_array", render_size=200, render_grid=True)
    for env in (plain, fancy):
        env.reset(seed=0, options={"layout": scene()})
    a, b = plain.render(), fancy.render()
    assert (a != b).any(axis=2).mean() > 0.05
    # the lidar hit on the box face is drawn in red
    reds = (b[..., 0] > 180) & (b[..., 1] < 80) & (b[..., 2] < 80)
    assert reds.sum() > 10


def test_every_scenario_renders() -> None:
    env = IndoorEnv("empty", render_mode="rgb_array", render_size=120, render_grid=True)
    for name in env.scenarios.names:
        env.reset(seed=1, options={"scenario": name})
        env.step(2)
        frame = env.render()
        assert frame.shape == (120, 120, 3)
        assert (frame == ROBOT_BLUE).all(axis=2).any()


def test_render_without_mode_warns_and_returns_none() -> None:
    env = IndoorEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_human_mode_opens_a_headless_window() -> None:
    assert os.environ.get("SDL_VIDEODRIVER") == "dummy"
    env = IndoorEnv("pedestrians", render_mode="human", render_size=100)
    env.metadata = {**env.metadata, "render_fps": 1000}
    env.reset(seed=0)
    for _ in range(3):
        env.step(2)
    import pygame

    surface = pygame.display.get_surface()
    assert surface is not None and surface.get_size() == (100, 100)
    env.close()
    assert env._viewer is None
