"""``msviper envs list`` and ``msviper envs show``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from msviper_gym.cli import main
from msviper_gym.cli.envs import CliEnvsError, rollout_frames, write_frames


def test_list_shows_ids_scenarios_and_spaces(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["envs", "list"]) == 0
    out = capsys.readouterr().out
    assert "MSViper/Indoor-v0" in out
    assert "Box(213,)" in out and "Discrete(15)" in out
    assert "empty -> static -> pedestrians -> crowd" in out
    assert "blockade" in out and "doorway" in out


def test_show_writes_a_png_strip(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "strip.png"
    args = ["envs", "show", "MSViper/Indoor-v0", "--scenario", "static", "--steps", "20"]
    assert main([*args, "--size", "120", "--every", "5", "-o", str(out)]) == 0
    image = Image.open(out)
    # 20 steps, every 5th frame plus the first: 5 frames side by side
    assert image.size == (5 * 120, 120)
    assert len(np.unique(np.asarray(image).reshape(-1, 3), axis=0)) > 3
    assert "wrote" in capsys.readouterr().out


def test_show_writes_an_animated_gif(tmp_path: Path) -> None:
    out = tmp_path / "episode.gif"
    argv = ["envs", "show", "MSViper/Indoor-v0", "--steps", "12", "--size", "96", "-o", str(out)]
    assert main(argv) == 0
    frames, info = rollout_frames("MSViper/Indoor-v0", seed=0, steps=12, every=5, size=96)
    assert not (info["is_success"] or info["collision"] or info["timeout"])
    assert len(frames) == 3  # the first frame, then after steps 5 and 10
    image = Image.open(out)
    assert image.format == "GIF" and image.n_frames == len(frames)


def test_same_seed_same_frames() -> None:
    a, _ = rollout_frames("MSViper/Indoor-v0", scenario="pedestrians", seed=3, steps=10, size=64)
    b, _ = rollout_frames("MSViper/Indoor-v0", scenario="pedestrians", seed=3, steps=10, size=64)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["envs", "show", "MSViper/Indor-v0"], "Did you mean 'MSViper/Indoor-v0'"),
        (["envs", "show", "MSViper/Indoor-v0", "--scenario", "crwd"], "Did you mean 'crowd'"),
        (["envs", "show", "MSViper/Indoor-v0", "-o", "x.jpg"], "must end in .gif or .png"),
        (["envs", "show", "MSViper/Indoor-v0", "--policy", "missing.json"], "no such policy file"),
    ],
)
def test_bad_input_is_one_line(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_write_frames_leaves_nothing_on_failure(tmp_path: Path) -> None:
    with pytest.raises(CliEnvsError, match="no frames"):
        write_frames([], tmp_path / "x.gif")
    with pytest.raises(CliEnvsError, match="does not exist"):
        write_frames([np.zeros((4, 4, 3), np.uint8)], tmp_path / "missing" / "x.png")
    assert list(tmp_path.iterdir()) == []


def test_show_policy_does_not_unpickle_an_expert(tmp_path: Path) -> None:
    """A payload in the expert's pickled entries does not run (issue 14); the shipped expert
    still drives the episode."""
    from msviper_gym.resources import expert_path
    from tests.test_experts import _with_payload

    marker = tmp_path / "marker"
    hostile = _with_payload(Path(expert_path("indoor")), tmp_path / "hostile.zip", marker)
    out = tmp_path / "episode.png"
    argv = ["envs", "show", "MSViper/Indoor-v0", "--policy", str(hostile), "--steps", "6",
            "--size", "64", "-o", str(out)]  # fmt: skip
    assert main(argv) == 0 and out.exists()
    assert not marker.exists()
