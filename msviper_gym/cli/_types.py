"""argparse ``type=`` converters shared by the command groups (the ones the experiments'
options use, :mod:`msviper_gym.experiments.spec`)."""

from __future__ import annotations

from msviper_gym.experiments.spec import non_negative_int, positive_int

__all__ = ["non_negative_int", "positive_int"]
