"""Lidar geometry shared by envs and wrappers."""

from __future__ import annotations

import numpy as np
import pytest

from msviper_gym.sensors import LidarSpec


def test_default_is_the_papers_lidar() -> None:
    spec = LidarSpec()
    assert spec.n_beams == 512 and spec.max_range == 4.0
    angles = spec.angles
    assert angles.shape == (512,)
    assert angles[0] == pytest.approx(-2 * np.pi / 3) and angles[-1] == pytest.approx(2 * np.pi / 3)
    assert np.all(np.diff(angles) > 0)  # beam 0 is the rightmost, counter-clockwise after


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"n_beams": 0}, "n_beams"),
        ({"fov": (1.0, -1.0)}, "fov"),
        ({"max_range": 0.0}, "max_range"),
    ],
)
def test_bad_geometry_is_refused(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        LidarSpec(**kwargs)
