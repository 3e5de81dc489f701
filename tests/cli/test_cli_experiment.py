"""``msviper experiment``: every experiment is reachable from the command line."""

from __future__ import annotations

import pytest

from msviper_gym.cli import main
from msviper_gym.experiments import EXPERIMENTS


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_each_experiment_has_a_command(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["experiment", name, "--help"])
    assert exit_info.value.code == 0
    assert f"msviper experiment {name}" in capsys.readouterr().out


def test_every_option_comes_from_a_config_field(capsys: pytest.CaptureFixture[str]) -> None:
    from msviper_gym.experiments.spec import spec_fields

    for name, experiment in EXPERIMENTS.items():
        with pytest.raises(SystemExit):
            main(["experiment", name, "--help"])
        text = capsys.readouterr().out
        for f in spec_fields(experiment.config_class()):
            flag = f.metadata["flag"] or "--" + f.name.replace("_", "-")
            assert flag in text, (name, flag)


def test_table2_bad_row_is_one_line(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["experiment", "table2", "--rows", "frezing", "--out", str(tmp_path / "t2")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "unknown row 'frezing'" in err and "Did you mean 'freezing'" in err
    assert not (tmp_path / "t2").exists()
