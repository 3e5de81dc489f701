"""``msviper demo`` in FindFollow-v0 and Terrain-v0: each env's defaults, fix and pictures."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from msviper_gym.experiments.demo import (
    DEFAULT_SPEC,
    ENV_DEMOS,
    FIX_STEPS,
    OTHER_ENV_DEMO,
    PIPELINE,
    QUICK_BUDGET,
    DemoConfig,
    DemoError,
    DemoRun,
    PolicyEntry,
    Step,
    env_demo,
    prepare,
    run_demo,
)
from msviper_gym.report import ReportError, Trajectory, plot_trajectories, plot_trajectory

FINDFOLLOW = "MSViper/FindFollow-v0"
TERRAIN = "MSViper/Terrain-v0"


def assert_png(path: Path) -> None:
    assert path.is_file() and path.stat().st_size > 5_000, path
    with Image.open(path) as img:
        assert img.format == "PNG" and min(img.size) >= 300
        colours = img.convert("RGB").getcolors(maxcolors=1 << 20)
        assert colours is None or len(colours) > 10


# ---------------------------------------------------------------------------- the env's defaults
def test_each_env_declares_its_fix_and_the_other_envs_get_none() -> None:
    assert env_demo("MSViper/Indoor-v0").fix == "freezing"
    assert env_demo(FINDFOLLOW).fix == "freezing"
    assert env_demo(TERRAIN).fix == "vibration" and env_demo(TERRAIN).series == "vibration"
    assert env_demo("CartPole-v1") is OTHER_ENV_DEMO and OTHER_ENV_DEMO.fix is None
    assert all(e.fix is None or e.fix in FIX_STEPS for e in ENV_DEMOS.values())


def test_settings_not_given_come_from_the_env() -> None:
    # Indoor's defaults are the config's own: the Indoor demo runs as before
    assert DemoConfig.from_settings() == DemoConfig()
    assert DemoConfig.quick_budget() == DemoConfig(**QUICK_BUDGET, quick=True)
    ff = DemoConfig.from_settings(env_id=FINDFOLLOW)
    assert (ff.fix_scenario, ff.spec) == ("exit", DEFAULT_SPEC)
    tr = DemoConfig.from_settings(env_id=TERRAIN)
    assert (tr.fix_scenario, tr.spec) == ("rough", None)
    for key, value in ENV_DEMOS[TERRAIN].settings.items():
        assert getattr(tr, key) == value
    # the quick budget replaces the env's budget, keeps its fix; a given setting wins
    quick = DemoConfig.quick_budget(env_id=TERRAIN, fix_scenario="bumps")
    assert quick.budget == QUICK_BUDGET["budget"] and quick.spec is None
    assert quick.fix_scenario == "bumps"
    other = DemoConfig.from_settings(env_id="CartPole-v1")
    assert other.fix_scenario is None and other.spec is None


def test_the_command_line_gives_the_env_defaults_and_its_command_gives_them_back() -> None:
    from msviper_gym.cli import build_parser
    from msviper_gym.experiments import EXPERIMENTS
    from msviper_gym.experiments.spec import command_line

    demo = EXPERIMENTS["demo"]
    config = demo.config_from(build_parser().parse_args(["demo", "--env", TERRAIN]))
    assert config == DemoConfig.from_settings(env_id=TERRAIN)
    command = command_line(["msviper", "demo"], config)
    again = demo.config_from(build_parser().parse_args(shlex.split(command)[1:]))
    assert again == config


def test_the_default_expert_is_the_envs_shipped_one() -> None:
    from msviper_gym import resources
    from msviper_gym.experiments.expert import default_expert, resolve_expert_path

    assert default_expert(FINDFOLLOW) == "findfollow" and default_expert(TERRAIN) == "terrain"
    assert default_expert("MSViper/Indoor-v0") == resources.DEFAULT_EXPERT
    assert resolve_expert_path(None, env_id=FINDFOLLOW) == resources.expert_path("findfollow")
    assert resolve_expert_path(None, env_id=TERRAIN) == resources.expert_path("terrain")
    with pytest.raises(DemoError, match=r"no shipped expert for CartPole-v1.*--expert ZIP"):
        resolve_expert_path(None, env_id="CartPole-v1", error=DemoError)


def test_a_fix_stage_the_env_lacks_is_refused_before_any_work(tmp_path) -> None:
    out = tmp_path / "r"
    # the constructor keeps Indoor's stage; from_settings would give FindFollow's
    with pytest.raises(DemoError, match=r"unknown fix_scenario 'blockade' of "
                                        r"MSViper/FindFollow-v0; expected one of \['exit'"):
        prepare(DemoConfig(env_id=FINDFOLLOW, out=str(out)), verbose=False)
    assert not out.exists()


# ---------------------------------------------------------------------------- the pictures
def _trajectory(name: str, *, target: bool = False, terrain: bool = False,
                shift: float = 0.0) -> Trajectory:
    t = np.linspace(0.0, 1.0, 31)
    poses = np.column_stack([2 + 6 * t, 3 + 2 * t + shift, np.zeros_like(t)])
    peds = None
    if target:
        peds = np.stack([np.column_stack([3 + 6 * t, 3 + 2 * t]),
                         np.column_stack([8 - 4 * t, 6 + 0 * t])], axis=1)
    heights = extent = None
    frames = {0: np.full((240, 240, 3), 200, dtype=np.uint8)}
    if terrain:
        grid = np.linspace(-6, 6, 49)
        heights = 0.3 * np.sin(grid[None, :]) * np.cos(grid[:, None])
        extent = (-6.0, 6.0, -6.0, 6.0)
    return Trajectory(
        policy=name, scenario="s", seed=7, poses=poses, goal=np.array([8.0, 5.0]),
        room=(12.0, 12.0), actions=np.zeros(30, dtype=np.int64), rewards=np.ones(30),
        outcome="success", dt=0.1, peds=peds, frames=frames, target=0 if target else None,
        extent=extent, heights=heights,
        series={"vibration": np.abs(np.sin(t[1:] * 7 + shift))} if terrain else {},
    )


def test_the_person_path_and_the_terrain_are_drawn(tmp_path) -> None:
    ff = _trajectory("A", target=True)
    np.testing.assert_array_equal(ff.target_path, ff.peds[:, 0])
    assert_png(plot_trajectory(ff, tmp_path / "ff.png"))
    assert_png(plot_trajectories({"A": ff, "B": _trajectory("B", target=True, shift=0.5)},
                                 tmp_path / "ff_all.png"))
    tr = {"before": _trajectory("before", terrain=True),
          "after": _trajectory("after", terrain=True, shift=0.4)}
    plain = plot_trajectories(tr, tmp_path / "plain.png")
    with_series = plot_trajectories(tr, tmp_path / "series.png", series="vibration",
                                    series_label="V_b", crop=1.0)
    assert_png(with_series)
    with Image.open(plain) as a, Image.open(with_series) as b:
        assert b.size[1] > a.size[1]  # the V_b panel below the map
    with pytest.raises(ReportError, match="recorded no 'vibration' series"):
        plot_trajectories({"A": ff}, tmp_path / "x.png", series="vibration")


def test_the_envs_snapshots_name_the_person_and_the_terrain() -> None:
    import gymnasium as gym

    from msviper_gym.rollouts import world_snapshot

    env = gym.make(FINDFOLLOW)
    env.reset(seed=3)
    snap = world_snapshot(env)
    assert snap["target"] == 0 and snap["peds"].shape[1] == 2 and snap["robot"].shape == (3,)
    env.close()
    env = gym.make(TERRAIN)
    env.reset(seed=3)
    snap = world_snapshot(env)
    half = env.unwrapped.heightfield.half_size
    assert snap["frame_extent"] == (-half, half, -half, half)
    assert snap["heights"].shape == env.unwrapped.heightfield.heights.shape
    env.step(2)
    later = world_snapshot(env)
    assert "heights" not in later and later["robot"][:2].tolist() != snap["robot"][:2].tolist()
    env.close()


# ---------------------------------------------------------------------------- whole runs
# (quick budgets: 11 s and 17 s on this 2-core machine while it was otherwise idle)
def _rocking_split(run: DemoRun) -> None:
    """Split every leaf of the MSVIPER tree on ``roll_rate`` at 0.3 rad/s (both sides keeping
    its action): a tree that decides on the vibration space, as the quick budget's tiny tree
    need not."""
    from msviper_gym.policy import TreePolicy

    entry = run.policies["msviper"]
    tree = entry.tree.copy()
    feature = tree.feature_names.index("roll_rate")
    for leaf in np.flatnonzero(tree.is_leaf):
        action = int(tree.action[leaf])
        tree.split_leaf(int(leaf), feature=feature, threshold=0.3, left_action=action,
                        right_action=action)
    run.policies["msviper"] = PolicyEntry("msviper", entry.label,
                                          TreePolicy.from_tree(tree, entry.policy), tree=tree,
                                          source="the distilled tree, split on roll_rate")


def test_the_findfollow_demo_draws_the_persons_path(tmp_path) -> None:
    out = tmp_path / "ff"
    run = run_demo(DemoConfig.quick_budget(env_id=FINDFOLLOW, out=str(out)), verbose=False)
    assert run.expert_path.parent.name == "findfollow"  # the env's shipped expert
    assert run.fix_plan and run.config.fix_scenario == "exit"  # the freezing step ran there
    readme = (out / "README.md").read_text()
    assert "# MSVIPER demo: MSViper/FindFollow-v0" in readme
    assert "the dashed red line is the person's path" in readme
    for traj in run.trajectories.values():
        assert traj.target == 0 and traj.target_path.shape == (traj.steps + 1, 2)
        assert traj.replay_consistent
    for rel in ("trajectories/all.png", "trajectories/expert.png", "trajectories/msviper.png"):
        assert_png(out / rel)
        assert f"({rel})" in readme
    data = json.loads((out / "trajectories" / "trajectories.json").read_text())
    assert len(data["msviper"]["person_path"]) == len(data["msviper"]["path"])


def test_the_terrain_demo_fixes_vibration_and_draws_vb_along_the_paths(tmp_path) -> None:
    out = tmp_path / "tr"
    config = DemoConfig.quick_budget(env_id=TERRAIN, out=str(out), fix_always=True,
                                     test_stages="final")
    k = [s.name for s in PIPELINE].index("distil MSVIPER") + 1
    pipeline = [*PIPELINE[:k], Step("split on roll rate", _rocking_split, lambda c, n: 1.0),
                *PIPELINE[k:]]
    run = run_demo(config, verbose=False, pipeline=pipeline)
    assert run.expert_path.parent.name == "terrain"  # the env's shipped expert
    assert run.fix_kind == "vibration" and run.verification == {}  # no spec on Terrain
    plan = run.fix_plan
    assert plan["detection_seeds"] == run.seeds["fix_detection_seeds"]
    assert len(plan["candidates"]) == 8 and plan["chosen"] is not None
    assert plan["candidates"][plan["chosen"]]["n_plus"] > 0
    readme = (out / "README.md").read_text()
    assert "## Detect and fix: vibration in `rough`" in readme
    assert "| V_b (rad/s) |" in readme  # the results table's column
    summary = run.summary("msviper")
    assert summary["vibration"] > 0
    assert run.fix is not None and "msviper_fixed" in run.policies
    assert run.policies["msviper_fixed"].label == "MSVIPER, vibration fixed"
    for rel in ("fix/vibration.json", "fix/vibration.md", "fix/before_after.png",
                "fix/trajectories.json", "trajectories/all.png"):
        assert (out / rel).is_file(), rel
        assert f"({rel})" in readme, rel
    assert_png(out / "fix" / "before_after.png")
    data = json.loads((out / "fix" / "trajectories.json").read_text())
    for key in ("before", "after"):
        traj = run.fix_trajectories[key]
        assert traj.heights is not None and traj.extent is not None
        assert len(data[key]["vibration"]) == traj.steps
        assert np.all(np.isfinite(traj.series["vibration"]))
