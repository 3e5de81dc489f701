"""The compact aggregated dataset: bit-packed binary features, atomic chunk files, gathering."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from msviper_gym.distill.dataset import AggregatedDataset, Chunk, ChunkFileError


def grid_state(n: int, seed: int = 0) -> np.ndarray:
    """Rows shaped like the paper's state: 210 binary cells + goal distance, angle, prev action."""
    rng = np.random.default_rng(seed)
    X = np.empty((n, 213), dtype=np.float64)
    X[:, :210] = rng.random((n, 210)) < 0.2
    X[:, 210] = rng.uniform(0, 10, n)
    X[:, 211] = rng.uniform(-np.pi, np.pi, n)
    X[:, 212] = rng.integers(0, 15, n)
    return X


def test_binary_features_are_bit_packed_and_round_trip_exactly() -> None:
    X = grid_state(500)
    y = np.arange(500) % 15
    chunk = Chunk.from_arrays(X, y)
    assert chunk.binary_cols.size == 210 and chunk.float_cols.tolist() == [210, 211, 212]
    assert chunk.bits.shape == (500, 27) and chunk.floats.dtype == np.float32
    np.testing.assert_array_equal(chunk.obs(), X.astype(np.float32))
    np.testing.assert_array_equal(
        chunk.obs(np.array([7, 3, 499])), X[[7, 3, 499]].astype(np.float32)
    )
    assert chunk.nbytes < 500 * (27 + 12 + 40)  # versus 852 bytes/row as float32
    # a previous action of 0/1 in every row of a chunk is stored as a bit too (still exact)
    X2 = X.copy()
    X2[:, 212] = np.arange(500) % 2
    np.testing.assert_array_equal(Chunk.from_arrays(X2, y).obs(), X2.astype(np.float32))


def test_chunk_file_round_trip_is_atomic(tmp_path) -> None:
    X = grid_state(100, seed=1)
    episodes = {"seed": np.arange(4), "length": np.full(4, 25)}
    chunk = Chunk.from_arrays(
        X,
        np.arange(100) % 6,
        columns={"reward": np.linspace(0, 1, 100), "terminated": np.arange(100) % 25 == 24},
        episodes=episodes,
        gap=np.linspace(1, 2, 100),
        meta={"iteration": 3, "scenario": "crowd"},
    )
    path = tmp_path / "iter_00003.npz"
    chunk.save(path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["iter_00003.npz"]  # no temporary left
    back = Chunk.load(path)
    np.testing.assert_array_equal(back.obs(), chunk.obs())
    for name in chunk.columns:
        np.testing.assert_array_equal(back.columns[name], chunk.columns[name])
    np.testing.assert_array_equal(back.gap, chunk.gap)
    np.testing.assert_array_equal(back.episodes["length"], episodes["length"])
    assert back.meta == {"iteration": 3, "scenario": "crowd"}


def test_damaged_chunk_files_are_reported(tmp_path) -> None:
    path = tmp_path / "c.npz"
    Chunk.from_arrays(grid_state(50), np.zeros(50, int)).save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # truncated
    with pytest.raises(ChunkFileError, match=r"c\.npz"):
        Chunk.load(path)
    np.savez(path, foo=np.zeros(3))  # a valid npz that is not a chunk
    with pytest.raises(ChunkFileError, match="malformed"):
        Chunk.load(path)


def test_labels_must_be_action_ids() -> None:
    with pytest.raises(ValueError, match="labels"):
        Chunk.from_arrays(np.zeros((3, 2)), np.array([0, -1, 2]))
    with pytest.raises(ValueError, match="expected 3 labels"):
        Chunk.from_arrays(np.zeros((3, 2)), np.array([0, 1]))


def test_take_gathers_across_chunks_with_different_packings() -> None:
    a = grid_state(40, seed=2)
    b = grid_state(30, seed=3)
    b[:, 5] = 0.5  # not binary in this chunk
    data = AggregatedDataset(
        [
            Chunk.from_arrays(a, np.zeros(40, int), gap=np.full(40, 1.0)),
            Chunk.from_arrays(b, np.ones(30, int), gap=np.full(30, 2.0)),
        ]
    )
    assert len(data) == 70 and data.has_gap
    rows = np.array([69, 0, 39, 40, 5, 55])
    X, y, gap = data.take(rows)
    full = np.concatenate([a, b]).astype(np.float32)
    np.testing.assert_array_equal(X, full[rows])
    np.testing.assert_array_equal(y, [1, 0, 0, 1, 0, 1])
    np.testing.assert_array_equal(gap, [2, 1, 1, 2, 1, 2])
    Xall, _yall, _ = data.take()
    np.testing.assert_array_equal(Xall, full)
    with pytest.raises(IndexError):
        data.take(np.array([70]))
    s = data.summary()
    assert s["n_samples"] == 70 and s["label_counts"] == {0: 40, 1: 30}


@settings(max_examples=30, deadline=None)
@given(
    st.integers(1, 30),
    st.integers(1, 20),
    st.integers(0, 2**31 - 1),
)
def test_any_mix_of_binary_and_continuous_columns_round_trips(n: int, d: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, d))
    binary = rng.random(d) < 0.5
    X[:, binary] = rng.random((n, int(binary.sum()))) < 0.5
    chunk = Chunk.from_arrays(X, rng.integers(0, 5, n))
    np.testing.assert_array_equal(chunk.obs(), X.astype(np.float32))
    assert set(chunk.binary_cols.tolist()) >= set(np.flatnonzero(binary).tolist())
