"""``msviper_gym.seeds``: every seed range, disjoint, and the blocks the experiments draw."""

from __future__ import annotations

import itertools

import pytest

from msviper_gym import seeds
from msviper_gym.seeds import SeedRangeError


def test_the_ranges_are_disjoint_and_in_32_bits() -> None:
    ordered = sorted(seeds.RANGES, key=lambda r: r.start)
    for a, b in itertools.pairwise(ordered):
        assert a.stop <= b.start, (a.name, b.name)
    assert ordered[0].start == 0 and ordered[-1].stop <= 2**32


def test_the_distillers_streams_fit_their_ranges() -> None:
    assert seeds.TRAINING.stop >= seeds.TRAIN_SPAN
    assert seeds.SELECTION.start == seeds.EVAL_BASE
    assert seeds.SELECTION.stop > seeds.EVAL_BASE + seeds.EVAL_SPAN


def test_the_distiller_uses_these_constants() -> None:
    from msviper_gym.distill import distiller

    assert distiller.derive_seed is seeds.derive_seed
    assert (distiller._TRAIN_SPAN, distiller._EVAL_BASE) == (seeds.TRAIN_SPAN, seeds.EVAL_BASE)


@pytest.mark.parametrize("draw", [seeds.test_seeds, seeds.detection_seeds, seeds.heldout_seeds])
def test_every_block_lies_inside_its_range(draw) -> None:
    rng = {seeds.test_seeds: seeds.TEST, seeds.detection_seeds: seeds.TABLE2_DETECTION,
           seeds.heldout_seeds: seeds.TABLE2_HELDOUT}[draw]
    for s in (0, 1, rng.max_seed):
        block = draw(s, rng.stride)
        assert block.start in rng and block.stop - 1 in rng
    assert draw(1, 5).start == draw(0, 5).start + rng.stride
    with pytest.raises(SeedRangeError, match="too large"):
        draw(rng.max_seed + 1, rng.stride)
    with pytest.raises(SeedRangeError, match="at most"):
        draw(0, rng.stride + 1)
    with pytest.raises(SeedRangeError, match="integer >= 0"):
        draw(-1, 1)


def test_the_demos_fix_seeds_follow_its_test_seeds_in_the_same_block() -> None:
    test = seeds.test_seeds(3, seeds.FIX_OFFSET)
    fix = seeds.fix_seeds(3, 499)
    assert fix.start == test.stop and fix.stop == seeds.test_seeds(4, 1).start
    with pytest.raises(SeedRangeError, match="at most 499 fix episodes"):
        seeds.fix_seeds(3, 500)


def test_used_seeds_reads_the_histories() -> None:
    from types import SimpleNamespace

    history = [{"rollout_seed": 10, "eval_trials": [{"seed": 2**31 + 1}]},
               {"rollout_seed": 20, "eval_trials": []}]
    fitted = SimpleNamespace(n_trajectories=2, history_=history)
    train, select = seeds.used_seeds({"a": fitted, "b": fitted})
    assert train == {10, 11, 20, 21} and select == {2**31 + 1}
