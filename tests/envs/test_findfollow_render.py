"""Rendering of the find-and-follow env (rooms, person, view cone, robot) and ``msviper envs show``."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from msviper_gym.cli import main
from msviper_gym.envs.findfollow import FindFollowEnv, WarehouseLayout
from msviper_gym.envs.indoor import WorldLayout

ROBOT_BLUE = (40, 90, 220)
PERSON_RED = (215, 40, 40)
WORKER = (235, 140, 40)
SHELF = (150, 110, 70)
WALL = (60, 60, 60)
START_ROOM = (218, 228, 245)
FLOOR = (238, 238, 232)


def pixel(frame: np.ndarray, room: tuple[float, float], x: float, y: float) -> tuple[int, ...]:
    """Colour of the pixel at world point (x, y) (the renderer's own transform)."""
    size = frame.shape[0]
    w, h = room
    pad = 0.04 * size
    scale = (size - 2 * pad) / max(w, h)
    ox, oy = (size - scale * w) / 2, (size + scale * h) / 2
    return tuple(int(c) for c in frame[int(oy - scale * y), int(ox + scale * x)])


def is_cone(colour: tuple[int, ...]) -> bool:
    r, g, b = colour
    return r > 200 and g > 200 and b < 200  # yellow over the floor


def test_rgb_array_draws_rooms_person_cone_and_robot() -> None:
    world = WorldLayout.build(
        room=(12.0, 10.0), robot=(2.0, 5.0, 0.0), goal=(11.0, 5.0),
        boxes=[((7.0, 5.0), (0.6, 3.0), 0.0)],
        pedestrians=[{"pos": (5.0, 5.0), "radius": 0.3, "speed": 0.6,
                      "waypoints": [(5.0, 5.0), (5.0, 8.0)]},
                     {"pos": (10.0, 2.0), "radius": 0.3}],
    )
    layout = WarehouseLayout.build(world, rooms=[[0.0, 0.0, 6.0, 10.0], [6.0, 0.0, 12.0, 10.0]])
    env = FindFollowEnv("follow", render_mode="rgb_array", render_size=300)
    env.reset(seed=0, options={"layout": layout})
    frame = env.render()
    room = (12.0, 10.0)
    assert frame.shape == (300, 300, 3) and frame.dtype == np.uint8
    assert pixel(frame, room, 2.0 - 0.1, 5.0 + 0.1) == ROBOT_BLUE
    assert pixel(frame, room, 5.0 + 0.15, 5.0 - 0.15) == PERSON_RED
    assert pixel(frame, room, 10.0, 2.0) == WORKER
    assert pixel(frame, room, 1.0, 9.0) == START_ROOM  # the start room is tinted
    assert pixel(frame, room, 9.0, 8.5) == FLOOR
    assert is_cone(pixel(frame, room, 4.0, 4.0))  # in the field of view
    assert not is_cone(pixel(frame, room, 8.0, 5.0))  # behind the box: occluded
    assert not is_cone(pixel(frame, room, 1.0, 5.0))  # behind the robot


def test_generated_warehouse_shows_walls_and_shelves() -> None:
    env = FindFollowEnv("find", render_mode="rgb_array", render_size=240)
    counts = {"shelf": 0, "wall": 0, "blue": 0}
    for seed in range(3):
        env.reset(seed=seed)
        frame = env.render()
        counts["shelf"] += int((frame == SHELF).all(axis=2).sum())
        counts["wall"] += int((frame == WALL).all(axis=2).sum())
        counts["blue"] += int((frame == ROBOT_BLUE).all(axis=2).sum())
    assert all(v > 0 for v in counts.values()), counts


def test_render_without_mode_warns_and_human_mode_is_headless() -> None:
    env = FindFollowEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None
    assert os.environ.get("SDL_VIDEODRIVER") == "dummy"
    env = FindFollowEnv("exit", render_mode="human", render_size=100)
    env.metadata = {**env.metadata, "render_fps": 1000}
    env.reset(seed=0)
    env.step(2)
    import pygame

    assert pygame.display.get_surface().get_size() == (100, 100)
    env.close()
    assert env._viewer is None


def test_envs_show_renders_an_episode(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "episode.gif"
    args = ["envs", "show", "MSViper/FindFollow-v0", "--scenario", "follow", "--steps", "12",
            "--size", "96", "--every", "4", "-o", str(out)]
    assert main(args) == 0
    image = Image.open(out)
    assert image.format == "GIF" and image.n_frames >= 2
    assert "wrote" in capsys.readouterr().out
    assert main(["envs", "show", "MSViper/FindFollow-v0", "--scenario", "folow",
                 "-o", str(tmp_path / "x.png")]) != 0
    assert "Did you mean 'follow'" in capsys.readouterr().err
