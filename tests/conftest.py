"""Test-wide settings: headless rendering, seeded property tests."""

from __future__ import annotations

import os

from hypothesis import settings

# Property tests draw the same examples on every run and machine (randomness is seeded
# everywhere); a test that wants more or fewer examples still sets them itself.
settings.register_profile("msviper", derandomize=True, database=None, deadline=None)
settings.load_profile("msviper")

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
