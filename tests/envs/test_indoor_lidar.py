"""Lidar ray casting of the indoor env: exact against a brute-force reference, culling, noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from msviper_gym.envs.indoor import IndoorEnv, WorldLayout, load_scenarios, sample_layout
from msviper_gym.envs.indoor.lidar import beam_tables, cast_scan
from msviper_gym.sensors import LidarSpec


def reference_scan(layout: WorldLayout, spec: LidarSpec) -> np.ndarray:
    """Every beam against every object (no culling), in world coordinates, float64."""
    x, y, th = layout.robot
    ang = spec.angles + th
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)  # (B, 2)
    best = np.full(spec.n_beams, spec.max_range)
    for ax, ay, bx, by, _nx, _ny in layout.segments:
        # solve p + t d = a + u (b - a)
        e = np.array([bx - ax, by - ay])
        w = np.array([ax - x, ay - y])
        den = d[:, 0] * e[1] - d[:, 1] * e[0]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t = (w[0] * e[1] - w[1] * e[0]) / den
            u = (w[0] * d[:, 1] - w[1] * d[:, 0]) / den
        ok = (den != 0) & (t >= 0) & (u >= 0) & (u <= 1)
        best = np.where(ok & (t < best), t, best)
    discs = [tuple(c) for c in layout.circles] + [
        (*p, r) for p, r in zip(layout.ped_pos, layout.ped_radius, strict=True)
    ]
    for cx, cy, r in discs:
        c = np.array([cx - x, cy - y])
        if c @ c <= r * r:  # the sensor inside a circle: every beam reads 0
            best[:] = 0.0
            continue
        proj = d @ c
        disc = r * r - (c @ c - proj**2)
        with np.errstate(invalid="ignore"):
            t = np.maximum(proj - np.sqrt(disc), 0.0)
        ok = (disc >= 0) & (proj > 0)
        best = np.where(ok & (t < best), t, best)
    return best


# A beam that grazes a circle hits at proj - sqrt(disc) with disc near 0: float64 rounding of
# ~1e-16 in disc becomes ~1e-8 m in the range (sqrt), so the two exact casts agree to 1e-6 m
# (a micrometre) rather than to 1e-9 m everywhere.
ATOL = 1e-6


def cast(layout: WorldLayout, spec: LidarSpec) -> np.ndarray:
    cos, sin, params = beam_tables(spec)
    out = np.empty(spec.n_beams)
    cast_scan(layout.robot, layout.segments, layout.segments.shape[0], layout.circles,
              layout.circles.shape[0], layout.ped_pos, layout.ped_radius,
              layout.ped_pos.shape[0], cos, sin, params, out)
    return out


@pytest.mark.parametrize("scenario", ["static", "pedestrians", "crowd", "blockade", "doorway"])
def test_scan_matches_brute_force_on_sampled_worlds(scenario: str) -> None:
    scenarios = load_scenarios()
    rng = np.random.default_rng(7)
    spec = scenarios.lidar.spec()
    for _ in range(25):
        layout = sample_layout(scenarios.get(scenario), scenarios.robot, rng)
        # look from a few random free poses as well as the start pose
        layout.robot[2] = rng.uniform(-math.pi, math.pi)
        np.testing.assert_allclose(cast(layout, spec), reference_scan(layout, spec), rtol=0, atol=ATOL)


@settings(max_examples=200, deadline=None)
@example(  # a beam tangent to the pillar (found by hypothesis)
    x=1.0, y=1.0, th=2.220446049250313e-16, cx=0.0, cy=0.0, r=1.0, ax=0.0, ay=0.0, bx=0.0,
    by=0.0, n_beams=1, fov=(-math.pi, math.pi),
)
@given(
    x=st.floats(0.5, 5.5), y=st.floats(0.5, 5.5), th=st.floats(-math.pi, math.pi),
    cx=st.floats(-1.0, 7.0), cy=st.floats(-1.0, 7.0), r=st.floats(0.05, 2.5),
    ax=st.floats(-1.0, 7.0), ay=st.floats(-1.0, 7.0), bx=st.floats(-1.0, 7.0), by=st.floats(-1.0, 7.0),
    n_beams=st.sampled_from([1, 2, 7, 64, 512]),
    fov=st.sampled_from([(-2 * math.pi / 3, 2 * math.pi / 3), (-math.pi, math.pi), (0.3, 2.0)]),
)
def test_scan_matches_brute_force_for_any_geometry(x, y, th, cx, cy, r, ax, ay, bx, by, n_beams, fov) -> None:
    """Culling by range, facing and angular interval never drops a hit (wrap-around at ±π too).

    The robot stays outside the box: a box's faces are one-sided (seen only from outside).
    """
    assume(math.hypot(x - 3.0, y - 3.0) > 0.5)
    spec = LidarSpec(n_beams=n_beams, fov=fov, max_range=4.0)
    layout = WorldLayout.build(
        room=(6.0, 6.0), robot=(x, y, th), goal=(1.0, 1.0), segments=[((ax, ay), (bx, by))],
        pillars=[(cx, cy, r)], boxes=[((3.0, 3.0), (0.8, 0.5), 0.3)],
    )
    np.testing.assert_allclose(cast(layout, spec), reference_scan(layout, spec), rtol=0, atol=ATOL)


def test_known_distances_in_an_empty_room() -> None:
    layout = WorldLayout.build(room=(10.0, 6.0), robot=(2.0, 3.0, 0.0), goal=(8.0, 3.0))
    spec = LidarSpec(n_beams=3, fov=(-math.pi / 2, math.pi / 2), max_range=10.0)
    scan = cast(layout, spec)
    # beam 0 points right (-y): wall y=0 at 3 m; beam 1 ahead: wall x=10 at 8 m; beam 2 left
    np.testing.assert_allclose(scan, [3.0, 8.0, 3.0], atol=1e-12)
    short = LidarSpec(n_beams=3, fov=(-math.pi / 2, math.pi / 2), max_range=4.0)
    np.testing.assert_allclose(cast(layout, short), [3.0, 4.0, 3.0], atol=1e-12)


def test_pedestrian_and_pillar_are_seen_as_circles() -> None:
    layout = WorldLayout.build(
        room=(10.0, 10.0), robot=(5.0, 5.0, math.pi / 2), goal=(1.0, 1.0),
        pillars=[(5.0, 7.0, 0.5)], pedestrians=[{"pos": (3.0, 5.0), "radius": 0.3}],
    )
    spec = LidarSpec(n_beams=3, fov=(0.0, math.pi / 2), max_range=4.0)
    scan = cast(layout, spec)
    # heading +y: beam 0 ahead hits the pillar at 2 - 0.5; beam 2 (left, -x) the pedestrian
    np.testing.assert_allclose(scan[[0, 2]], [1.5, 1.7], atol=1e-12)


def test_back_faces_of_boxes_do_not_change_the_scan() -> None:
    rng = np.random.default_rng(3)
    spec = LidarSpec()
    for _ in range(20):
        boxes = [((rng.uniform(1, 9), rng.uniform(1, 9)), (rng.uniform(0.2, 2), rng.uniform(0.2, 2)),
                  rng.uniform(0, math.pi)) for _ in range(6)]
        one_sided = WorldLayout.build(room=(10.0, 10.0), robot=(5.0, 5.0, rng.uniform(-3, 3)),
                                      goal=(1, 1), boxes=boxes)
        two_sided = WorldLayout.build(room=(10.0, 10.0), robot=tuple(one_sided.robot), goal=(1, 1),
                                      boxes=boxes)
        two_sided.segments[:, 4:] = 0.0
        np.testing.assert_array_equal(cast(one_sided, spec), cast(two_sided, spec))


def test_noise_and_dropout_are_seeded_and_bounded() -> None:
    env = IndoorEnv("static", lidar_noise_std=0.05, lidar_dropout=0.1)
    clean = IndoorEnv("static")
    obs, _ = env.reset(seed=4)
    obs_clean, _ = clean.reset(seed=4)
    scan, ref = obs["scan"], obs_clean["scan"]
    assert scan.dtype == np.float32
    assert np.all((scan >= 0) & (scan <= 4.0))
    dropped = (scan == 4.0) & (ref < 4.0)
    assert 0.02 < dropped.mean() < 0.25
    kept = scan < 4.0
    noise = (scan - ref)[kept & (ref < 3.5) & (ref > 0.5)]
    assert 0.03 < noise.std() < 0.07
    again, _ = IndoorEnv("static", lidar_noise_std=0.05, lidar_dropout=0.1).reset(seed=4)
    np.testing.assert_array_equal(again["scan"], scan)
    obs2, *_ = env.step(3)
    assert not np.array_equal(obs2["scan"], scan)  # fresh noise every step


def test_lidar_spec_override_changes_the_scan_shape() -> None:
    env = IndoorEnv("empty", lidar=LidarSpec(n_beams=90, max_range=6.0))
    obs, _ = env.reset(seed=0)
    assert obs["scan"].shape == (90,)
    assert env.observation_space["scan"].high.max() == np.float32(6.0)
    assert env.lidar_spec.n_beams == 90


def _one_beam_scan(x: float, y: float, heading: float, reach: float, segs: np.ndarray,
                   circles: np.ndarray) -> float:
    """The reading of a one-beam ``cast_scan`` (beam angle 0, the scan's own culls)."""
    out = np.empty(1)
    cast_scan(np.array([x, y, heading]), segs, len(segs), circles, len(circles), np.zeros((1, 2)),
              np.zeros(1), 0, np.ones(1), np.zeros(1), np.array([0.0, 0.0, reach]), out)
    return float(out[0])


@pytest.mark.parametrize("scenario", ["static", "doorway"])
def test_cast_ray_is_a_one_beam_scan_bit_for_bit(scenario: str) -> None:
    """``cast_ray`` (the FindFollow detector's sight line) reads exactly what a one-beam
    ``cast_scan`` reads, from random points towards random targets, boxes, thin walls and
    pillars included (the robot inside a pillar reads 0)."""
    from msviper_gym.envs.indoor.lidar import cast_ray

    s = load_scenarios()
    rng = np.random.default_rng(7)
    checked = hits = 0
    for _ in range(8):
        layout = sample_layout(s.get(scenario), s.robot, rng)
        segs, circles = layout.segments, layout.circles
        if scenario == "static" and len(circles) == 0:
            circles = np.array([[2.0, 2.0, 0.4]])
        width, height = layout.room
        for _ in range(200):
            x, y, tx, ty = rng.uniform(0.0, 1.0, 4) * (width, height, width, height)
            d = math.hypot(tx - x, ty - y)
            heading = math.atan2(ty - y, tx - x)
            box = (min(x, tx) - 1e-6, min(y, ty) - 1e-6, max(x, tx) + 1e-6, max(y, ty) + 1e-6)
            near = np.array([k for k, (ax, ay, bx, by, _nx, _ny) in enumerate(segs)
                             if not (max(ax, bx) < box[0] or min(ax, bx) > box[2]
                                     or max(ay, by) < box[1] or min(ay, by) > box[3])], dtype=int)
            expected = _one_beam_scan(x, y, heading, d, segs[near].reshape(-1, 6), circles)
            got = cast_ray(x, y, heading, d, segs, len(segs), circles, len(circles), *box)
            assert np.float64(got).tobytes() == np.float64(expected).tobytes()
            checked += 1
            hits += expected < d
    assert checked == 1600 and 0 < hits < checked  # both clear and blocked sight lines occur
