"""scan → occupancy grid: GridSpec, scan_to_grid and GridEncoder against analytic scenes."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from msviper_gym.errors import MsviperError
from msviper_gym.sensors import LidarSpec
from msviper_gym.wrappers import GridEncoder, GridSpec, GridSpecError, ScanShapeError, scan_to_grid

LIDAR = LidarSpec()
GRID = GridSpec()
W = (LIDAR.fov[1] - LIDAR.fov[0]) / 10  # sector width, 4π/30


# ---------------------------------------------------------------- analytic scenes (ray casting)
def cast(lidar: LidarSpec, circles=(), segments=()) -> np.ndarray:
    """Ranges of a lidar at the origin facing +x among circles (cx, cy, rho) and segments."""
    angles = lidar.angles
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    ranges = np.full(lidar.n_beams, lidar.max_range)
    for cx, cy, rho in circles:
        b = d @ np.array([cx, cy])
        disc = b * b - (cx * cx + cy * cy - rho * rho)
        hit = disc >= 0
        t = b - np.sqrt(np.where(hit, disc, 0.0))
        ok = hit & (t > 0)
        ranges = np.where(ok, np.minimum(ranges, t), ranges)
    for (x0, y0), (x1, y1) in segments:
        e = np.array([x1 - x0, y1 - y0])
        denom = d[:, 0] * (-e[1]) - d[:, 1] * (-e[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (x0 * (-e[1]) - y0 * (-e[0])) / denom
            u = (d[:, 0] * y0 - d[:, 1] * x0) / denom
        ok = (np.abs(denom) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
        ranges = np.where(ok, np.minimum(ranges, t), ranges)
    return np.minimum(ranges, lidar.max_range)


def lit(grid: np.ndarray, n_sectors: int = 10) -> set[tuple[int, int]]:
    """The (ring, sector) pairs of the cells that are 1."""
    return {divmod(int(c), n_sectors) for c in np.flatnonzero(grid)}


def sector_center(s: int) -> float:
    return LIDAR.fov[0] + (s + 0.5) * W


def polar(r: float, theta: float) -> tuple[float, float]:
    return r * math.cos(theta), r * math.sin(theta)


# ---------------------------------------------------------------- GridSpec
def test_default_grid_spec_is_the_papers():
    assert GRID.ring_edges == (0.1, 0.3, 0.5, 0.7, 1.0, 2.0, 3.0, 4.0)
    assert (GRID.n_rings, GRID.n_sectors, GRID.n_cells) == (7, 10, 70)
    # The paper's ring heights: 0.2, 0.2, 0.2, 0.3, 1, 1, 1 m starting 10 cm out.
    assert np.allclose(np.diff(GRID.ring_edges), [0.2, 0.2, 0.2, 0.3, 1, 1, 1])
    assert GRID.near == "clamp"


def test_cell_index_is_ring_major_and_invertible():
    assert GRID.cell_index(0, 0) == 0
    assert GRID.cell_index(0, 9) == 9
    assert GRID.cell_index(2, 3) == 23
    assert GRID.cell_index(6, 9) == 69
    for cell in range(70):
        assert GRID.cell_index(*GRID.ring_sector(cell)) == cell
    with pytest.raises(IndexError, match="ring=7"):
        GRID.cell_index(7, 0)
    with pytest.raises(IndexError):
        GRID.ring_sector(70)


def test_sector_edges_split_the_fov_equally_rightmost_first():
    edges = GRID.sector_edges(LIDAR)
    assert edges.shape == (11,)
    assert edges[0] == pytest.approx(-2 * math.pi / 3) and edges[-1] == pytest.approx(
        2 * math.pi / 3
    )
    assert np.allclose(np.diff(edges), W)


def test_beam_sectors_agree_with_the_beam_angles():
    sectors = GRID.beam_sectors(LIDAR)
    from_angles = np.floor((LIDAR.angles - LIDAR.fov[0]) / W).astype(int).clip(0, 9)
    assert np.array_equal(sectors, from_angles)
    assert sectors[0] == 0 and sectors[-1] == 9  # beam 0 rightmost, last beam leftmost
    assert np.all(np.diff(sectors) >= 0)  # counter-clockwise
    # 512 beams over 10 sectors: every sector has 51 or 52 beams.
    assert set(np.bincount(sectors).tolist()) <= {51, 52}


def test_beam_on_a_sector_boundary_belongs_to_the_left_sector():
    lidar = LidarSpec(n_beams=11)  # beam i sits exactly on boundary i
    assert GridSpec().beam_sectors(lidar).tolist() == [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9]
    assert GridSpec(n_sectors=3).beam_sectors(LidarSpec(n_beams=1)).tolist() == [0]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"ring_edges": (0.5,)}, "between 2 and"),
        ({"ring_edges": (0.1, 0.3, 0.3)}, "strictly increasing"),
        ({"ring_edges": (-0.1, 0.3)}, ">= 0"),
        ({"ring_edges": (0.1, float("inf"))}, "finite"),
        ({"ring_edges": "abc"}, "sequence of numbers"),
        ({"ring_edges": tuple(range(40))}, "between 2 and"),
        ({"n_sectors": 0}, "n_sectors"),
        ({"n_sectors": 2.5}, "n_sectors"),
        ({"near": "clip"}, "Did you mean 'clamp'"),
    ],
)
def test_grid_spec_rejects_bad_values(kwargs, match):
    with pytest.raises(GridSpecError, match=match) as info:
        GridSpec(**kwargs)
    assert isinstance(info.value, MsviperError) and isinstance(info.value, ValueError)


def test_grid_spec_normalises_types_and_is_hashable():
    spec = GridSpec(ring_edges=[0, 1, 2], n_sectors=np.int64(4))
    assert spec.ring_edges == (0.0, 1.0, 2.0) and type(spec.n_sectors) is int
    assert hash(spec) == hash(GridSpec(ring_edges=(0.0, 1.0, 2.0), n_sectors=4))


# ---------------------------------------------------------------- analytic scenes
def test_empty_scan_lights_nothing():
    grid = scan_to_grid(np.full(512, 4.0, np.float32))
    assert grid.shape == (70,) and grid.dtype == np.uint8
    assert not grid.any()


@pytest.mark.parametrize(
    ("r", "sector", "ring"),
    [(0.2, 0, 0), (0.4, 2, 1), (0.6, 4, 2), (0.85, 5, 3), (1.5, 6, 4), (2.5, 8, 5), (3.5, 9, 6)],
)
def test_small_obstacle_lights_exactly_its_cell(r, sector, ring):
    # A post of radius rho (2 cm near, 5 cm far, so that some beams hit it) centred at
    # r + rho in the middle of the sector: its face spans ranges r .. r + rho.
    rho = 0.02 if r < 1.0 else 0.05
    scan = cast(LIDAR, circles=[(*polar(r + rho, sector_center(sector)), rho)])
    assert (scan < LIDAR.max_range).sum() >= 1
    assert lit(scan_to_grid(scan)) == {(ring, sector)}


def test_single_beam_point_obstacle_at_range_and_angle():
    for beam, r in [(0, 0.15), (100, 1.2), (255, 2.0), (256, 3.999), (511, 0.5)]:
        scan = np.full(512, 4.0)
        scan[beam] = r
        ring = int(np.searchsorted(GRID.ring_edges, r, side="right") - 1)
        sector = int(np.clip((LIDAR.angles[beam] - LIDAR.fov[0]) // W, 0, 9))
        assert lit(scan_to_grid(scan)) == {(ring, sector)}


def test_wall_ahead_lights_the_derived_cells():
    # A wall across the front at x = 1.5: a beam at angle θ ends at 1.5 / cos θ, so
    # ring 4 [1, 2) for |θ| < acos(0.75) = 0.723, ring 5 [2, 3) up to acos(0.5) = 1.047,
    # ring 6 [3, 4) up to acos(0.375) = 1.186, beyond that no hit. Sector edges are at
    # ±0.419, ±0.838, ±1.257 rad, which gives:
    scan = cast(LIDAR, segments=[((1.5, -10.0), (1.5, 10.0))])
    expected = {(4, s) for s in (3, 4, 5, 6)} | {(5, s) for s in (2, 3, 6, 7)} | {(6, 2), (6, 7)}
    assert lit(scan_to_grid(scan)) == expected


def test_wall_on_the_right_side():
    # A wall along y = -0.6 from x = -1 to x = 1 (the robot's right): the rightmost beam
    # (θ = -2π/3) ends at 0.6 / sin(2π/3) = 0.693 (ring 2), the beam straight right
    # (θ = -π/2, sector 1 since sector 1 spans [-1.676, -1.257)) at 0.6 (ring 2); the wall
    # ends at x = 1, i.e. at θ = -atan2(0.6, 1) = -0.540 and range 1.166 (ring 4, sector 3).
    scan = cast(LIDAR, segments=[((-1.0, -0.6), (1.0, -0.6))])
    cells = lit(scan_to_grid(scan))
    assert {(2, 0), (2, 1)} <= cells
    assert all(s <= 3 for _, s in cells)  # nothing to the left of sector 3
    assert (4, 3) in cells
    assert cells == _reference_cells(scan)


def test_two_obstacles_in_one_sector_light_two_rings():
    theta = sector_center(7)
    scan = cast(
        LIDAR,
        circles=[(*polar(0.45, theta - 0.1), 0.03), (*polar(3.2, theta + 0.1), 0.05)],
    )
    assert lit(scan_to_grid(scan)) == {(1, 7), (6, 7)}


# ---------------------------------------------------------------- edges and special readings
def test_reading_on_an_edge_belongs_to_the_outer_ring():
    for k, edge in enumerate(GRID.ring_edges[:-1]):
        for dtype in (np.float32, np.float64):
            scan = np.full(512, 4.0, dtype)
            scan[300] = edge
            assert lit(scan_to_grid(scan)) == {(k, 5)}, (edge, dtype)


def test_max_range_and_beyond_is_no_hit():
    scan = np.full(512, 4.0)
    scan[10:20] = [4.0, 4.5, np.inf, np.nan, 3.9999, 4.0, 1e9, np.nan, 4.0, 4.0]
    assert lit(scan_to_grid(scan)) == {(6, 0)}  # only the 3.9999 reading


def test_near_readings_clamp_to_ring_zero_or_are_ignored():
    scan = np.full(512, 4.0)
    scan[[0, 200, 400]] = [0.0, 0.05, -1.0]
    assert lit(scan_to_grid(scan)) == {(0, 0), (0, 3), (0, 7)}
    assert not scan_to_grid(scan, grid_spec=GridSpec(near="ignore")).any()


def test_grid_shorter_than_the_lidar_range_drops_far_readings():
    spec = GridSpec(ring_edges=(0.1, 1.0, 2.0), n_sectors=4)
    scan = np.full(512, 4.0)
    scan[[0, 300, 510]] = [0.5, 1.99, 2.0]
    assert lit(scan_to_grid(scan, grid_spec=spec), 4) == {(0, 0), (1, 2)}


def test_lidar_range_shorter_than_the_grid_stops_at_max_range():
    lidar = LidarSpec(n_beams=8, fov=(-1.0, 1.0), max_range=2.5)
    spec = GridSpec(ring_edges=(0.0, 2.0, 3.0), n_sectors=2)
    scan = np.array([2.5, 2.4, 2.5, 2.5, 2.5, 2.5, 2.5, 1.0])
    assert lit(scan_to_grid(scan, lidar, spec), 2) == {(1, 0), (0, 1)}


def test_batches_keep_their_leading_dims():
    rng = np.random.default_rng(3)
    scans = rng.uniform(0.0, 5.0, (2, 3, 512)).astype(np.float32)
    grids = scan_to_grid(scans)
    assert grids.shape == (2, 3, 70)
    for i in range(2):
        for j in range(3):
            assert np.array_equal(grids[i, j], scan_to_grid(scans[i, j]))
    assert scan_to_grid(np.zeros((0, 512))).shape == (0, 70)


def test_non_contiguous_and_integer_scans():
    rng = np.random.default_rng(4)
    scans = rng.uniform(0.0, 5.0, (512, 6))
    assert np.array_equal(scan_to_grid(scans.T), scan_to_grid(np.ascontiguousarray(scans.T)))
    ints = np.full(512, 4, dtype=np.int64)
    ints[256] = 2
    assert lit(scan_to_grid(ints)) == {(5, 5)}


def test_wrong_beam_count_is_a_typed_error():
    with pytest.raises(ScanShapeError, match=r"shape \(500,\).*n_beams=512"):
        scan_to_grid(np.zeros(500))
    with pytest.raises(ScanShapeError):
        scan_to_grid(np.float32(1.0))


def test_encoder_writes_into_out_and_matches_scan_to_grid():
    rng = np.random.default_rng(5)
    scans = rng.uniform(0.0, 5.0, (4, 512))
    enc = GridEncoder()
    out = np.full((4, 70), 7, dtype=np.float32)
    assert enc(scans, out=out) is out
    assert np.array_equal(out, scan_to_grid(scans))
    with pytest.raises(ValueError, match="out must be"):
        enc(scans, out=np.zeros((4, 71), np.uint8))


# ---------------------------------------------------------------- against a plain reference
def _reference_cells(scan, lidar=LIDAR, spec=GRID) -> set[tuple[int, int]]:
    """Pure-Python grid of one scan, following the documented rules literally."""
    scan = np.asarray(scan)
    dtype = scan.dtype.type if scan.dtype in (np.float32, np.float64) else np.float64
    edges = [float(dtype(e)) for e in spec.ring_edges]
    max_r = float(dtype(lidar.max_range))
    cells = set()
    n = lidar.n_beams
    for i, value in enumerate(scan.tolist()):
        r = float(dtype(value))
        if math.isnan(r) or r >= max_r or r >= edges[-1]:
            continue
        frac = Fraction(i, n - 1) if n > 1 else Fraction(0)
        sector = min(math.floor(frac * spec.n_sectors), spec.n_sectors - 1)
        if r < edges[0]:
            if spec.near == "ignore":
                continue
            cells.add((0, sector))
            continue
        ring = max(k for k in range(spec.n_rings) if edges[k] <= r)
        cells.add((ring, sector))
    return cells


@st.composite
def _scenes(draw):
    n_beams = draw(st.integers(1, 40))
    lo = draw(st.floats(-3.0, 0.0))
    hi = draw(st.floats(lo + 0.1, 3.2))
    max_range = draw(st.sampled_from([1.0, 2.5, 4.0, 6.0]))
    edges = sorted(
        draw(
            st.sets(
                st.sampled_from([0.0, 0.1, 0.3, 0.5, 0.7, 1.0, 2.0, 3.0, 4.0, 5.0]),
                min_size=2,
                max_size=9,
            )
        )
    )
    spec = GridSpec(
        ring_edges=tuple(edges),
        n_sectors=draw(st.integers(1, 12)),
        near=draw(st.sampled_from(["clamp", "ignore"])),
    )
    special = st.sampled_from([*edges, max_range, -0.5, 0.0, math.nan, math.inf, 1e6])
    values = draw(
        st.lists(st.one_of(special, st.floats(0.0, 7.0)), min_size=n_beams, max_size=n_beams)
    )
    dtype = draw(st.sampled_from([np.float32, np.float64]))
    return (
        LidarSpec(n_beams=n_beams, fov=(lo, hi), max_range=max_range),
        spec,
        np.array(values, dtype=dtype),
    )


@settings(max_examples=300, deadline=None)
@given(_scenes())
def test_scan_to_grid_matches_the_reference(scene):
    lidar, spec, scan = scene
    grid = scan_to_grid(scan, lidar, spec)
    assert grid.shape == (spec.n_cells,)
    assert set(np.unique(grid).tolist()) <= {0, 1}
    assert lit(grid, spec.n_sectors) == _reference_cells(scan, lidar, spec)


def test_random_default_scans_match_the_reference():
    rng = np.random.default_rng(6)
    scans = np.minimum(rng.uniform(0.0, 4.6, (20, 512)), 4.0).astype(np.float32)
    scans[:, ::7] = 4.0
    for scan, grid in zip(scans, scan_to_grid(scans), strict=True):
        assert lit(grid) == _reference_cells(scan)
