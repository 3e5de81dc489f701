"""Lidar geometry shared by envs and wrappers."""

from __future__ import annotations

import numpy as np
import pytest

from msviper_gym.errors import MsviperError
from msviper_gym.sensors import GridSpec, GridSpecError, LidarSpec, LidarSpecError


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
    with pytest.raises(LidarSpecError, match=message) as err:
        LidarSpec(**kwargs)
    assert isinstance(err.value, ValueError) and isinstance(err.value, MsviperError)


def test_the_grid_shape_is_a_sensor_description_re_exported_by_the_wrappers() -> None:
    from msviper_gym import wrappers
    from msviper_gym.wrappers import grid

    assert grid.GridSpec is wrappers.GridSpec is GridSpec
    assert grid.GridSpecError is GridSpecError
    spec = GridSpec()
    assert (spec.n_rings, spec.n_sectors, spec.n_cells) == (7, 10, 70)
    with pytest.raises(GridSpecError, match=r"unknown near mode 'clmap'.*Did you mean 'clamp'"):
        GridSpec(near="clmap")
