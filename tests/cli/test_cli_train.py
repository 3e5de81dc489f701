"""``msviper train`` refuses bad input before it trains anything (issue 14)."""

from __future__ import annotations

import pytest

from msviper_gym.cli import main


@pytest.mark.parametrize(("flag", "value"), [("--eval-episodes", "0"), ("--n-envs", "0"),
                                             ("--seed", "-1")])  # fmt: skip
def test_bad_integers_stop_before_training(tmp_path, capsys, flag: str, value: str) -> None:
    with pytest.raises(SystemExit) as info:
        main(["train", "--env", "MSViper/Indoor-v0", "--out", str(tmp_path / "o"), flag, value])
    assert info.value.code == 2 and f"argument {flag}" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_an_existing_expert_is_not_replaced_silently(tmp_path, capsys, monkeypatch) -> None:
    import msviper_gym.training

    def no_training(*args, **kwargs):
        raise AssertionError("training started")

    monkeypatch.setattr(msviper_gym.training, "train_expert", no_training)
    (tmp_path / "expert.zip").write_bytes(b"a trained expert")
    assert main(["train", "--env", "MSViper/Indoor-v0", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "already holds an expert.zip; pass --overwrite" in err
    assert (tmp_path / "expert.zip").read_bytes() == b"a trained expert"
