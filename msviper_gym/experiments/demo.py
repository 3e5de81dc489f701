"""The main job: distil an expert with SSVIPER and MSVIPER, test, report.

::

    msviper demo                                  # the shipped Indoor expert, default budget
    msviper demo --expert ppo.zip --out reports/mine --seed 3
    msviper demo --quick                          # a tiny budget (seconds), for tests
    msviper demo --env MSViper/Terrain-v0         # its shipped expert, its fix, its budget

>>> from msviper_gym.experiments.demo import DemoConfig, run_demo
>>> run = run_demo(DemoConfig(expert="ppo.zip", out="reports/a"))      # doctest: +SKIP
>>> run.out / "README.md", run.summary("msviper")["reward_per_timestep"]  # doctest: +SKIP

The pipeline
------------
:data:`PIPELINE` is the whole job, top to bottom. Each entry is a named step, a function of the
:class:`DemoRun` (every setting, in ``run.config``, plus everything the steps made so far)::

    load expert          the expert .zip (default: the env's shipped expert, registry.toml's
                         default_expert), its manifest
    distil SSVIPER       VIPER (DAgger) on the final curriculum stage only, the whole budget
    distil MSVIPER       DAgger on every curriculum stage in order (Algorithm 1), linear w_e
    detect and fix       the env's fix (:class:`EnvDemo`) on the MSVIPER tree. Freezing
                         (Indoor, FindFollow): the tree is measured on detection episodes of
                         ``blockade`` (FindFollow: ``exit``) first, and the fix is applied only
                         when it froze there (or with ``--fix-always``). Vibration (Terrain):
                         options chosen as Table III chooses them on detection episodes of
                         ``rough``, applied only when they lower V_b there. Then measured
                         before/after on held-out episodes, drawn on the same seed
    verify and repair    ``specs/indoor-safety.toml`` on the MSVIPER tree: the first property
                         (in file order) that it violates is shown with a witness, repaired by
                         the ``verified-repair`` modifier, verified again, and both trees are
                         measured on the held-out test episodes of the final stage
    evaluate             every policy in run.policies on held-out seeds, every test stage
    render trajectories  every policy in run.policies on the same test seed, final stage
    write report         README.md, metrics.json, episodes.json, plots/, trajectories/, trees/

The steps after the distillations work on whatever ``run.policies`` holds: ``detect and fix``
edits a copy of ``run.policies["msviper"].tree`` and adds the result to ``run.policies``, so the
edited tree is then tested, drawn and reported like the others.

Seeds (all from ``--seed``, all written to the report)
------------------------------------------------------
* ``seed`` is the distillation seed of both SSVIPER and MSVIPER. The distiller derives every
  random number from it: training episodes are reset with seeds below 2**30 (+ M), the candidate
  trees' selection trials (n_cv) with seeds from 2**31.
* Test episode ``k`` of every stage is reset with ``test_seed + k``, where
  ``test_seed = 3 * 2**29 + 1000 * seed`` (:func:`msviper_gym.seeds.test_seeds`): between the
  two ranges above, so no test episode is one the trees were trained or selected on. The run
  checks this against the seeds the distillers actually used and stops if any is shared.
* The fix step measures the tree on ``n_fix_detection_episodes`` detection episodes from seed
  ``test_seed + 500`` and before/after on the next ``n_fix_episodes``
  (:func:`msviper_gym.seeds.fix_seeds`). The verify-and-repair step measures on the test
  episodes of the final stage (the seeds of the results table).

The env
-------
Every step runs in the expert's env: ``env_id`` with the ``env_kwargs`` of the expert's
``manifest.json`` (e.g. ``action_set="standard"`` for ``experts/indoor-standard``), as Table I
does, so a tree distilled from the 6-action expert is distilled, fixed, repaired and tested in
the 6-action env. A modifier may then assign only those 6 actions: the fix options are chosen
from that env's action table (:func:`fix_options`), and the repair may assign only its ids.
* The trajectory images show test episode 0 of the final stage (seed ``test_seed``) for every
  policy: the same world, the same start.

The env's demo
--------------
What differs between envs is data, :data:`ENV_DEMOS` (an :class:`EnvDemo` per env id): the fix
(a key of :data:`FIX_STEPS`), the defaults of the settings a run does not give (the fix's stage,
the property file, the budget; :meth:`DemoConfig.from_settings` and the command line apply
them), a per-step ``info`` series (Terrain's V_b) shown in the results table and along the
fix's paths, and the crop of that picture. The pictures take what the env's world snapshot
gives (:func:`msviper_gym.rollouts.world_snapshot`): FindFollow's person, Terrain's heights.

Budget
------
:data:`DEFAULT_BUDGET` keeps the whole command within about five minutes on a 2-core machine
(see its comment for the measurement), in FindFollow-v0 too; Terrain-v0 takes a smaller one
(:data:`ENV_DEMOS`); :data:`QUICK_BUDGET` runs in seconds and exists for tests.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from msviper_gym import resources
from msviper_gym import seeds as seed_ranges

# the report step (README.md, metrics.json ...) and the policies' display names live there
from msviper_gym.experiments.demo_report import (
    FIXED_LABELS,
    LABELS,
    metrics_document,
    write_report,
)
from msviper_gym.experiments.spec import EpisodeCaps, RunSpecError, positive_int, setting
from msviper_gym.seeds import FIX_OFFSET, SeedRangeError, fix_seeds, test_seeds, used_seeds

__all__ = [
    "DEFAULT_BUDGET",
    "PIPELINE",
    "QUICK_BUDGET",
    "TEST_SEED_BASE",
    "DemoConfig",
    "DemoError",
    "DemoRun",
    "PolicyEntry",
    "Step",
    "first_violated",
    "fix_options",
    "manifest_env_kwargs",
    "prepare",
    "run_demo",
]

#: Budget of ``msviper demo``: the presets' shared defaults (ours; the paper gives none of them
#: for Table I): 400 expert-labelled trajectories per method (MSVIPER: 4 stages x N = 10
#: iterations x M = 10 trajectories, with DAgger; SSVIPER: 40 iterations on the final stage),
#: 128 leaves, n_s = 30,000 samples per tree, n_cv = 20 selection trials per candidate on the
#: final stage; and 50 test episodes per stage and policy. ``None``: the preset's own value. The
#: report's "Run" section gives each step's time (the README's demo paragraph, the measurement).
DEFAULT_BUDGET: dict[str, Any] = {
    "budget": 400,
    "max_leaf_nodes": 128,
    "n_iter": None,
    "n_trajectories": None,
    "sample_size": None,
    "n_eval_episodes": None,
    "n_test_episodes": 50,
}

#: Budget of ``msviper demo --quick``: one iteration of 2 trajectories per stage, tiny episodes.
QUICK_BUDGET: dict[str, Any] = {
    "budget": 8,
    "n_trajectories": 2,
    "sample_size": 400,
    "n_eval_episodes": 2,
    "n_test_episodes": 2,
    "n_fix_episodes": 2,
    "n_fix_detection_episodes": 2,
    "trajectory_length": 60,
    "max_steps": 60,
    "render_size": 240,
}

#: Test episodes are reset with seeds from here (see the module docstring).
TEST_SEED_BASE = seed_ranges.TEST.start
TEST_STAGES = ("all", "final")

#: The freezing fix of the demo in the expanded (15-action) env: what :func:`fix_options`
#: returns for :data:`~msviper_gym.actions.EXPANDED_ACTIONS`.
FIX_OPTIONS: dict[str, Any] = {
    "stop_actions": [1, 3, 5, 7, 8],
    "rule": "forced",
    "right_action": 11,
    "left_action": 12,
}

#: The property file the verify-and-repair step checks (``None``: no such step).
DEFAULT_SPEC = "specs/indoor-safety.toml"


@dataclass(frozen=True)
class EnvDemo:
    """What the demo does in one env: the defaults it takes there, the fix it applies and how
    it draws the paths (one entry of :data:`ENV_DEMOS` per env; the steps read it, no step
    asks which env it runs in).

    Parameters
    ----------
    fix:
        The behaviour the detect-and-fix step fixes on the MSVIPER tree: a key of
        :data:`FIX_STEPS` (``"freezing"``, ``"vibration"``), ``None`` for no such step.
    settings:
        :class:`DemoConfig` defaults in this env, for every setting a run does not give
        (:meth:`DemoConfig.from_settings`, the command line): the fix's stage, the property
        file, a budget that keeps the run within five minutes here.
    series:
        A per-step ``info`` key (``"vibration"``: V_b) averaged over every step in the results
        table and drawn along the paths before and after the fix; ``None``: none.
    series_label:
        Its name in the tables and on the plot's axis.
    crop:
        Margin (m) of the fix's trajectory picture around the paths and the goal; ``None``: the
        whole world.
    why:
        Why this fix in this env, one sentence for the report.
    """

    fix: str | None = None
    settings: Mapping[str, Any] = field(default_factory=dict)
    series: str | None = None
    series_label: str | None = None
    crop: float | None = None
    why: str = ""


#: The demo in each env that has one (the key is the env id); any other env gets
#: :data:`OTHER_ENV_DEMO` (no fix step, no property file). Indoor's settings are
#: :class:`DemoConfig`'s own defaults.
ENV_DEMOS: dict[str, EnvDemo] = {
    "MSViper/Indoor-v0": EnvDemo(
        fix="freezing",
        why="a robot among boxes and people freezes in front of obstacles (the paper's Table II)",
    ),
    "MSViper/FindFollow-v0": EnvDemo(
        fix="freezing",
        # Indoor's budget: 3 min 19 s here with the machine nearly idle (README's demo)
        settings={"fix_scenario": "exit", "spec": DEFAULT_SPEC},
        why="the same robot and lidar as Indoor-v0; leaving a box-filled room (`exit`) is where "
            "a tree can freeze in front of an obstacle",
    ),
    "MSViper/Terrain-v0": EnvDemo(
        fix="vibration",
        # pybullet steps ~30x slower than the Indoor kernel: a quarter of Indoor's budget and
        # Table III's n_s = 10,000, 2 min 49 s here with the machine nearly idle; by its step
        # times Indoor's budget would take at least 6.5 min (README's demo)
        settings={"fix_scenario": "rough", "spec": None, "budget": 100, "sample_size": 10_000,
                  "n_eval_episodes": 10, "n_test_episodes": 20, "n_fix_episodes": 50},
        series="vibration",
        series_label="V_b (rad/s)",
        crop=3.0,
        why="an outdoor robot on open, uneven ground has no obstacle to freeze at; its "
            "behaviour to fix is the vibration V_b (the paper's Table III)",
    ),
}

#: The demo in an env :data:`ENV_DEMOS` does not list: distil, test and draw only.
OTHER_ENV_DEMO = EnvDemo(settings={"fix_scenario": None, "spec": None})


def env_demo(env_id: str) -> EnvDemo:
    """The :class:`EnvDemo` of ``env_id`` (:data:`ENV_DEMOS`, else :data:`OTHER_ENV_DEMO`)."""
    return ENV_DEMOS.get(env_id.rpartition(":")[2], OTHER_ENV_DEMO)


def fix_options(table: Any) -> tuple[dict[str, Any], str]:
    """The freezing fix's detector and modifier options for the env's action ``table``, and
    why, in one sentence for the report.

    The rule: Table II (reports/table2) found that our trees freeze by dithering between left
    and right turns on the spot rather than by stopping, so where the table has **turns that
    also drive forward at reduced speed** (linear fraction strictly between 0 and 1, full
    angular speed, one to each side), every zero-linear action counts as stopping, a cell counts
    as moving only when its box forbids a constant history (``rule="forced"``), and those slow
    turns replace the flagged leaves (a pure rotation cannot break a rotation dither). In the
    expanded table that is stop actions 1, 3, 5, 7, 8 and turns 11, 12 (:data:`FIX_OPTIONS`).
    A table without such turns (the 6-action standard set) gets the **paper's default rule**
    (no options): the stop action alone, rule ``"paper"``, the fastest pure rotations.
    """
    fr = table.fractions
    lin, ang = fr[:, 0], fr[:, 1]
    slow = (lin > 0) & (lin < 1) & (abs(ang) == 1)
    right = [a for a in range(table.n) if slow[a] and ang[a] < 0]
    left = [a for a in range(table.n) if slow[a] and ang[a] > 0]
    if right and left:
        opts = {
            "stop_actions": [a for a in range(table.n) if lin[a] == 0],
            "rule": "forced",
            "right_action": right[0],
            "left_action": left[0],
        }
        return opts, (
            f"the {table.name!r} action set has turns that also drive forward, so every "
            f"zero-linear action ({opts['stop_actions']}) counts as stopping, rule 'forced', "
            f"and flagged leaves get {table.names[right[0]]} ({right[0]}) or "
            f"{table.names[left[0]]} ({left[0]}): our trees freeze by dithering on the spot "
            "(Table II), which a pure rotation cannot break"
        )
    return {}, (
        f"the {table.name!r} action set has no turn that also drives forward, so the paper's "
        "default rule: the stop action alone, rule 'paper', the fastest pure rotations"
    )


class DemoError(RunSpecError):
    """Settings the demo cannot run with (no expert file, an unusable output folder ...)."""


def _int_or_none(text: str) -> int | None:
    return None if text.strip().lower() == "none" else positive_int(text)


def _text_or_none(text: str) -> str | None:
    return None if text.strip().lower() == "none" else text


def _one_seed(text: str) -> tuple[int, ...]:
    from msviper_gym.experiments.spec import non_negative_int

    return (non_negative_int(text),)


# ---------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class DemoConfig(EpisodeCaps):
    """Every setting of a demo run (written to the report as is): the
    :class:`~msviper_gym.experiments.spec.RunSpec` fields (env, expert, curriculum E, the one
    seed, N, M, n_s, n_cv, test episodes per stage, report folder), l_t and the step cap
    (:class:`~msviper_gym.experiments.spec.EpisodeCaps`), and

    Parameters
    ----------
    seeds:
        One seed: everything derives from it (see the module docstring).
    test_stages:
        ``"all"``: test on every stage of E; ``"final"``: on the final stage only.
    render_size:
        Side in pixels of the rendered frames behind the trajectory images.
    fix_scenario, n_fix_episodes:
        Stage in which the MSVIPER tree's freezing is fixed and measured (``None``: no fix
        step), and the held-out episodes measured there before and after.
    quick:
        Whether this is the ``--quick`` budget (recorded in the report).
    """

    error: ClassVar[type[RunSpecError]] = DemoError

    seeds: tuple[int, ...] = setting((0,), "the one seed of the run (default 0)",
                                     check="seeds", parse=_one_seed, flag="--seed", metavar="S")
    n_iter: int | None = setting(
        None, "iterations per stage N (default: from the budget); needs --budget none",
        check="positive_int_or_none", parse=positive_int, metavar="N")
    n_trajectories: int | None = setting(
        None, "trajectories per iteration M (default: the presets', 10)",
        check="positive_int_or_none", parse=positive_int, flag="--trajectories",
        aliases=("--n-trajectories",), metavar="M")
    sample_size: int | None = setting(
        None, "samples per tree n_s (default: the presets', 30000)", check="positive_int_or_none",
        parse=positive_int, metavar="NS")
    n_eval_episodes: int | None = setting(
        None, "selection trials per candidate on the final stage n_cv (default: the presets', 20)",
        check="positive_int_or_none", parse=positive_int, flag="--eval-episodes",
        aliases=("--n-eval-episodes",), metavar="K")
    budget: int | None = setting(
        DEFAULT_BUDGET["budget"],
        "expert-labelled trajectories per distillation, the same for SSVIPER and MSVIPER "
        "(default 400; none: N x M per stage)",
        check="positive_int_or_none", parse=_int_or_none, metavar="B")
    max_leaf_nodes: int = setting(
        DEFAULT_BUDGET["max_leaf_nodes"], "capacity of both trees in leaves (default 128)",
        check="positive_int", parse=positive_int, metavar="L")
    n_test_episodes: int = setting(
        DEFAULT_BUDGET["n_test_episodes"],
        "held-out test episodes per stage and policy (default 50)",
        check="positive_int", parse=positive_int, flag="--test-episodes", metavar="T")
    test_stages: str = setting("all", "the stages tested: every stage of E, or the final one",
                               check="one_of", choices=TEST_STAGES)
    render_size: int = setting(480, "side in pixels of the trajectory frames (default 480)",
                               check="positive_int", parse=positive_int, metavar="PX")
    fix_scenario: str | None = setting(
        "blockade", "the stage in which the MSVIPER tree's freezing is fixed (default blockade)",
        check="text_or_none", metavar="NAME")
    n_fix_episodes: int = setting(
        100, "held-out episodes before and after the fix (default 100)",
        check="positive_int", parse=positive_int, metavar="F")
    n_fix_detection_episodes: int = setting(
        20, "detection episodes on which the tree's freezing is measured before any fix "
        "(default 20)", check="positive_int", parse=positive_int, flag="--fix-detection-episodes",
        metavar="D")
    fix_always: bool = setting(
        False, "apply the freezing fix even when the tree froze in no detection episode",
        check="bool")
    spec: str | None = setting(
        DEFAULT_SPEC, f"property file verified and repaired on the MSVIPER tree (default "
        f"{DEFAULT_SPEC}; none: no such step)", check="text_or_none", parse=_text_or_none,
        metavar="FILE")
    quick: bool = setting(False, "a tiny budget (seconds): checks the pipeline", check="bool")

    @classmethod
    def quick_budget(cls, **settings: Any) -> DemoConfig:
        """The ``--quick`` configuration (:data:`QUICK_BUDGET`) in the env of ``settings``
        (its :class:`EnvDemo` defaults under it), updated by ``settings``."""
        return cls(**{**_env_settings(settings), **QUICK_BUDGET, "quick": True, **settings})

    @classmethod
    def from_settings(cls, **settings: Any) -> DemoConfig:
        """:meth:`quick_budget` when ``settings`` ask for ``quick``, else the defaults of the
        env of ``settings`` (``env_id``; its :class:`EnvDemo` ``settings`` over the field
        defaults) updated by ``settings``. Use it (not the constructor) for a run in another
        env than Indoor-v0, so that the fix's stage and the budget are that env's."""
        if settings.get("quick"):
            return cls.quick_budget(**settings)
        return cls(**{**_env_settings(settings), **settings})

    @property
    def seed(self) -> int:
        """The run's one seed."""
        return self.seeds[0]

    @property
    def test_seed(self) -> int:
        """Seed of test episode 0 (episode ``k``: ``test_seed + k``)."""
        return test_seeds(self.seed, 1)[0]

    def check(self) -> None:
        """The demo runs one seed, and its test and fix episodes fit the seed's block."""
        if len(self.seeds) != 1:
            raise DemoError(f"the demo runs one seed (--seed S), got seeds={list(self.seeds)}")
        if self.n_iter is not None and self.budget is not None:
            raise DemoError(
                f"give n_iter or budget, not both (n_iter={self.n_iter}, budget={self.budget}); "
                "a budget sets the iterations as budget / M (--budget none to give N)"
            )
        if self.n_test_episodes > FIX_OFFSET:
            raise DemoError(
                f"n_test_episodes must be at most {FIX_OFFSET} (the fix episodes follow them in "
                f"the seed's block), got {self.n_test_episodes}"
            )
        try:
            test_seeds(self.seed, self.n_test_episodes)
            fix_seeds(self.seed, self.n_fix_detection_episodes + self.n_fix_episodes - 1)
        except SeedRangeError as exc:
            raise DemoError(
                f"{exc} (n_fix_detection_episodes + n_fix_episodes - 1 = "
                f"{self.n_fix_detection_episodes + self.n_fix_episodes - 1})"
            ) from None
        # the default lives in the project folder (not in a wheel): without it the step is
        # skipped with a note; a spec the user names must exist
        if self.spec not in (None, DEFAULT_SPEC) and spec_path(self.spec) is None:
            raise DemoError(
                f"spec file {self.spec!r} not found (expected a TOML property file such as "
                f"{DEFAULT_SPEC}, or none)"
            )


def _env_settings(settings: Mapping[str, Any]) -> dict[str, Any]:
    """The :class:`EnvDemo` defaults of the env ``settings`` name (default Indoor-v0)."""
    env_id = settings.get("env_id", DemoConfig.__dataclass_fields__["env_id"].default)
    return dict(env_demo(str(env_id)).settings)


def spec_path(spec: str) -> Path | None:
    """The property file ``spec``: as given, else the shipped ``specs/`` file of that name
    (``specs/indoor-safety.toml`` is found from a source checkout and from an installed wheel);
    ``None`` when neither exists."""
    path = Path(spec)
    if path.is_file():
        return path
    if path.is_absolute() or (path.parent.name not in ("", "specs")):
        return None
    try:
        return resources.spec_path(path.name)
    except FileNotFoundError:
        return None


# ---------------------------------------------------------------------------- run state
@dataclass
class PolicyEntry:
    """A policy of the run: what acts (``policy``), its tree if it is one, and where it came
    from."""

    name: str
    label: str
    policy: Any
    tree: Any = None
    source: str = ""


@dataclass
class DemoRun:
    """The settings and everything the steps have made so far."""

    config: DemoConfig
    out: Path
    expert_path: Path
    command: str = ""
    verbose: bool = True
    scenarios: list[str] = field(default_factory=list)
    env_demo: EnvDemo = field(default_factory=EnvDemo)
    expert: Any = None
    expert_info: dict[str, Any] = field(default_factory=dict)
    distillers: dict[str, Any] = field(default_factory=dict)
    policies: dict[str, PolicyEntry] = field(default_factory=dict)
    evaluations: dict[str, dict[str, Any]] = field(default_factory=dict)
    trajectories: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    make_env: Any = None
    actions: Any = None
    fix: Any = None
    fix_kind: str | None = None
    fix_plan: dict[str, Any] = field(default_factory=dict)
    verification: dict[str, Any] = field(default_factory=dict)
    fix_trajectories: dict[str, Any] = field(default_factory=dict)
    seeds: dict[str, Any] = field(default_factory=dict)
    files: dict[str, str] = field(default_factory=dict)
    step_times: dict[str, float] = field(default_factory=dict)
    started: float = field(default_factory=time.perf_counter)
    wall_time: float | None = None
    console: Any = None

    @property
    def final_stage(self) -> str:
        """The last stage of the curriculum (SSVIPER's scenario, the main test stage)."""
        return self.scenarios[-1]

    @property
    def test_stages(self) -> list[str]:
        """The stages every policy is tested on (final stage last)."""
        return list(self.scenarios) if self.config.test_stages == "all" else [self.final_stage]

    def summary(self, policy: str, stage: str | None = None) -> dict[str, Any]:
        """Test summary of ``policy`` on ``stage`` (default: the final stage)."""
        return self.evaluations[policy][stage or self.final_stage].summary

    def log(self, message: str) -> None:
        """Print a line (when verbose)."""
        if self.verbose and self.console is not None:
            self.console.print(message)


# ---------------------------------------------------------------------------- the steps
def load_expert(run: DemoRun) -> None:
    """Load the expert and note what it is: file, checksum, algorithm, manifest."""
    from msviper_gym.experts import load_expert as load

    if run.expert is None:
        run.expert = load(run.expert_path)
    digest = None
    if run.expert_path.is_file():
        digest = hashlib.sha256(run.expert_path.read_bytes()).hexdigest()
    manifest_path = run.expert_path.with_name("manifest.json")
    manifest = None
    if manifest_path.is_file():
        try:
            manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            manifest = {"error": f"unreadable manifest: {exc}"}
    run.env_kwargs = manifest_env_kwargs(manifest, manifest_path)
    run.make_env = _env_factory(run.config.env_id, run.env_kwargs)
    from msviper_gym.rollouts import probe_env

    run.actions = probe_env(run.make_env, run.scenarios[-1], seed=0).action_table
    run.expert_info = {
        "path": str(run.expert_path),
        "sha256": digest,
        "fingerprint": run.expert.fingerprint(),
        "manifest": manifest,
        "env_kwargs": run.env_kwargs,
    }
    run.policies["expert"] = PolicyEntry(
        "expert", LABELS["expert"], run.expert, source=f"{run.expert_path.name} ({run.expert.name})"
    )
    run.log(
        f"expert: {run.expert_path} ({run.expert.fingerprint()}); env kwargs "
        f"{run.env_kwargs or '{}'}; stages: {' → '.join(run.scenarios)}"
    )


def manifest_env_kwargs(manifest: Any, path: Path) -> dict[str, Any]:
    """The ``env_kwargs`` of an expert's manifest (``{}`` without a manifest, the key, or a
    readable file): the env the expert was trained in, e.g. ``{"action_set": "standard"}``."""
    from msviper_gym.experiments.expert import manifest_env_kwargs as read

    if isinstance(manifest, dict) and "error" in manifest and len(manifest) == 1:
        return {}
    return read(manifest, path, error=DemoError)


def _env_factory(env_id: str, env_kwargs: dict[str, Any]) -> Any:
    """``env_id`` itself without kwargs (so the runs stay as they were), else a factory."""
    if not env_kwargs:
        return env_id
    from msviper_gym.rollouts import GymEnvFactory

    return GymEnvFactory(env_id, **env_kwargs)


def _distil(run: DemoRun, preset: str) -> None:
    """Distil the expert with ``preset`` at the run's budget and add the tree to the policies."""
    from msviper_gym.distill import make_distiller

    c = run.config
    overrides: dict[str, Any] = {
        k: getattr(c, k)
        for k in ("n_iter", "n_trajectories", "sample_size", "n_eval_episodes")
        if getattr(c, k) is not None
    }
    distiller = make_distiller(
        preset,
        scenarios=list(run.scenarios),
        budget=c.budget,
        max_leaf_nodes=c.max_leaf_nodes,
        trajectory_length=c.trajectory_length,
        eval_max_steps=c.max_steps,
        seed=c.seed,
        verbose=1 if run.verbose else 0,
        **overrides,
    )
    if run.env_kwargs:
        distiller.fit(run.expert, run.make_env)
    else:
        distiller.fit(run.expert, env_id=c.env_id)
    best = distiller.history_[distiller.best_index_]
    run.distillers[preset] = distiller
    run.policies[preset] = PolicyEntry(
        preset,
        LABELS[preset],
        distiller.policy_,
        tree=distiller.tree_,
        source=(
            f"iteration {distiller.best_index_ + 1} of {len(distiller.history_)} "
            f"({best['scenario']}, {best['samples']} samples in D), best of "
            f"{len(distiller.history_)} candidates by {distiller.n_eval_episodes} selection "
            f"trials on `{distiller.eval_scenarios_[-1]}`"
        ),
    )
    run.log(
        f"{LABELS[preset]}: selected tree (iteration {distiller.best_index_ + 1} of "
        f"{len(distiller.history_)}): {distiller.tree_.n_nodes} nodes, {distiller.tree_.n_leaves} "
        f"leaves, depth {distiller.tree_.depth}"
    )


def distil_ssviper(run: DemoRun) -> None:
    """SSVIPER: VIPER on the final stage only (the whole budget there)."""
    _distil(run, "ssviper")


def distil_msviper(run: DemoRun) -> None:
    """MSVIPER: Algorithm 1 with DAgger on every stage in curriculum order (the budget split
    evenly over the stages, linear stage weights)."""
    _distil(run, "msviper")


def detect_and_fix(run: DemoRun) -> None:
    """The env's fix (:attr:`EnvDemo.fix`, one of :data:`FIX_STEPS`) on the MSVIPER tree in
    ``fix_scenario``: :func:`fix_freezing` (Indoor, FindFollow) or :func:`fix_vibration`
    (Terrain); nothing without a fix or a stage."""
    kind = run.env_demo.fix
    if run.config.fix_scenario is None or kind is None:
        return
    run.fix_kind = kind
    FIX_STEPS[kind](run)


def fix_freezing(run: DemoRun) -> None:
    """Find the MSVIPER tree's freezing leaves (Algorithm 2, from boxes and the feature layout,
    options from :func:`fix_options`), measure the tree on ``n_fix_detection_episodes``
    detection episodes of ``fix_scenario``, and fix only what is there to fix.

    The behaviour when the tree froze in none of them (0% by the paper's count and 0% stalled,
    i.e. no translation for :data:`~msviper_gym.metrics.STALL_SECONDS` s): the fix is **not
    applied** and the report says so, beside the detector's findings. The leaves the detector
    flags are then leaves the tree does not reach while freezing, and turning them costs success
    for nothing (the earlier demo: 21 leaves edited, freezing 0% → 0%, success 96% → 90%). With
    ``fix_always`` the fix is applied anyway. When applied, the leaves are turned (Algorithm 3)
    and freezing, stalling, success and collision are measured before and after on the next
    ``n_fix_episodes`` held-out episodes, and one episode of each tree is drawn: the first
    held-out episode in which the original tree froze, if any did."""
    from msviper_gym.evaluation import evaluate
    from msviper_gym.fixes import detect_tree, fix_tree

    c = run.config
    if c.fix_scenario is None:
        return
    base = run.policies["msviper"]
    n_det = c.n_fix_detection_episodes
    block = fix_seeds(c.seed, n_det + c.n_fix_episodes - 1)
    start, eval_start = block.start, block.start + n_det
    options, why = fix_options(run.actions)
    findings = detect_tree(base.tree, "freezing", options=_detector_options(options),
                           actions=run.actions)
    detection = evaluate(base.tree, run.make_env, c.fix_scenario, n_det, start,
                         max_steps=c.max_steps).summary
    froze = any((detection.get(k) or 0) > 0 for k in ("freezing_rate", "stall_rate"))
    apply = froze or c.fix_always
    run.fix_plan = {
        "options": options,
        "why": why,
        "findings": len(findings.items),
        "detection_seeds": [start, start + n_det - 1],
        "detection": {k: detection.get(k) for k in
                      ("freezing_rate", "stall_rate", "success_rate", "collision_rate")},
        "froze": froze,
        "applied": apply,
    }
    run.seeds["fix_detection_seeds"] = [start, start + n_det - 1]
    run.log(
        f"freezing detector: {len(findings.items)} leaves flagged; on {n_det} detection "
        f"episodes of {c.fix_scenario} the tree froze in {_pct(detection.get('freezing_rate'))} "
        f"(paper's count), stalled in {_pct(detection.get('stall_rate'))}"
        + ("" if apply else "; nothing to fix, the fix is not applied")
    )
    if not apply:
        return
    report = fix_tree(
        base.tree,
        "freezing",
        make_env=run.make_env,
        scenario=c.fix_scenario,
        n_episodes=n_det,
        seed=start,
        eval_episodes=c.n_fix_episodes,
        eval_seed=eval_start,
        options=options,
    )
    mod = _keep_fix(run, report, base, eval_start, LABELS["msviper_fixed"], "freezing")
    # the episode to draw: the first held-out one in which the original tree froze. The fix
    # report keeps the rows of its before-run (episodes at the env's step cap); with another
    # cap (max_steps) the episodes are run once more at that cap
    if c.max_steps is None and report.before_run is not None:
        seed = report.before_run.first("freezing", default=eval_start)
    else:
        episodes = evaluate(
            base.tree, run.make_env, c.fix_scenario, c.n_fix_episodes, eval_start,
            max_steps=c.max_steps,
        ).episodes
        frozen = [e["seed"] for e in episodes if e["freezing"]]
        seed = frozen[0] if frozen else eval_start
    _draw_fix(run, base, seed, "freezing")
    before, after = report.before or {}, report.after or {}
    run.log(
        f"freezing fix in {c.fix_scenario}: {len(report.findings.items)} leaves found, N+ "
        f"{mod.n_plus} of {mod.n1}; freezing {_pct(before.get('freezing_rate'))} → "
        f"{_pct(after.get('freezing_rate'))}, success {_pct(before.get('success_rate'))} → "
        f"{_pct(after.get('success_rate'))}"
    )


def fix_vibration(run: DemoRun) -> None:
    """Lower the MSVIPER tree's vibration V_b with the vibration-space fix (Algorithms 8, 9),
    its options chosen as Table III chooses them (:mod:`msviper_gym.experiments.table3`), on
    detection episodes only.

    Every candidate of Table III's grid (:func:`~msviper_gym.experiments.table3.vibration_grid`
    over its default thresholds V, each with both mappings) is applied to a copy of the tree
    and measured on ``n_fix_detection_episodes`` detection episodes of ``fix_scenario``; among
    those that change a node and lose at most Table III's ``max_success_drop`` of success the
    lowest V_b wins (:func:`~msviper_gym.experiments.table2.select_candidate`). The fix is
    applied only when that candidate's V_b is below the tree's own on the same episodes (or
    with ``fix_always``); then V_b, success and the rest are measured before and after on the
    next ``n_fix_episodes`` held-out episodes, and the first of them is drawn for both trees
    with V_b along the path."""
    from msviper_gym.evaluation import measure_episodes
    from msviper_gym.experiments.table2 import select_candidate
    from msviper_gym.experiments.table2.search import try_options
    from msviper_gym.experiments.table3 import Table3Config, vibration_grid
    from msviper_gym.fixes import fix_tree
    from msviper_gym.rollouts import probe_env

    c = run.config
    base = run.policies["msviper"]
    n_det = c.n_fix_detection_episodes
    block = fix_seeds(c.seed, n_det + c.n_fix_episodes - 1)
    start, eval_start = block.start, block.start + n_det
    detection = list(range(start, start + n_det))
    info = probe_env(run.make_env, c.fix_scenario, seed=start)
    table3 = Table3Config()

    def measure(tree: Any) -> dict[str, Any]:
        return measure_episodes(tree, run.make_env, c.fix_scenario, seeds=detection,
                                layout=info.layout, env_info=info, max_steps=c.max_steps).summary

    baseline = measure(base.tree)
    candidates = []
    for cand in vibration_grid(table3.vibration_thresholds):
        change = try_options(base.tree, "vibration", run.make_env, c.fix_scenario,
                             range(start, start + n_det), cand["options"], int(info.n_actions))
        m = measure(change.tree) if change.n_plus else baseline
        candidates.append({
            "options": cand["options"], "n_found": len(change.findings),
            "n_plus": change.n_plus, "target": m["vibration"], "success": m["success_rate"],
            "final_success": m["success_rate"],
        })
    reference = {"success": baseline["success_rate"], "final_success": baseline["success_rate"]}
    chosen, kept = select_candidate(candidates, reference, table3.max_success_drop)
    lowers = chosen is not None and candidates[chosen]["target"] < baseline["vibration"]
    apply = chosen is not None and (lowers or c.fix_always)
    run.fix_plan = {
        "kind": "vibration",
        "why": run.env_demo.why,
        "grid": [cand["options"] for cand in candidates],
        "candidates": candidates,
        "chosen": chosen,
        "options": candidates[chosen]["options"] if chosen is not None else None,
        "kept_success": kept,
        "max_success_drop": table3.max_success_drop,
        "detection_seeds": [start, start + n_det - 1],
        "detection": {k: baseline.get(k) for k in
                      ("vibration", "success_rate", "collision_rate", "timeout_rate")},
        "lowers": lowers,
        "applied": apply,
    }
    run.seeds["fix_detection_seeds"] = [start, start + n_det - 1]
    run.log(
        f"vibration: the tree's V_b on {n_det} detection episodes of {c.fix_scenario} "
        f"{baseline['vibration']:.3f}; {len(candidates)} candidates, "
        + ("none changes a node" if chosen is None else
           f"chosen {candidates[chosen]['options']} (V_b {candidates[chosen]['target']:.3f}, "
           f"N+ {candidates[chosen]['n_plus']})")
        + ("" if apply else "; nothing to fix, the fix is not applied")
    )
    if not apply:
        return
    options = candidates[chosen]["options"]
    report = fix_tree(base.tree, "vibration", make_env=run.make_env, scenario=c.fix_scenario,
                      n_episodes=n_det, seed=start, eval_episodes=c.n_fix_episodes,
                      eval_seed=eval_start, options=options)
    mod = _keep_fix(run, report, base, eval_start, FIXED_LABELS["vibration"], "vibration")
    _draw_fix(run, base, eval_start, "vibration")
    before, after = report.before or {}, report.after or {}
    run.log(
        f"vibration fix in {c.fix_scenario}: N+ {mod.n_plus} of {mod.n1}; V_b "
        f"{_num(before.get('vibration'))} → {_num(after.get('vibration'))}, success "
        f"{_pct(before.get('success_rate'))} → {_pct(after.get('success_rate'))}"
    )


def _draw_fix(run: DemoRun, base: PolicyEntry, seed: int, kind: str) -> None:
    """Record the fix's episode ``seed`` of ``fix_scenario`` for the tree before the fix and,
    when it edited a node, after (with the env's :attr:`EnvDemo.series` per step)."""
    from msviper_gym.report import record_trajectory

    c = run.config
    run.seeds["fix_trajectory_seed"] = seed
    policies = {"before": base.policy}
    if "msviper_fixed" in run.policies:
        policies["after"] = run.policies["msviper_fixed"].policy
    series = run.env_demo.series
    for key, policy in policies.items():
        run.fix_trajectories[key] = record_trajectory(
            policy,
            c.env_id,
            c.fix_scenario,
            seed,
            name=f"MSVIPER {key} the fix",
            max_steps=c.max_steps,
            render_size=c.render_size,
            env_kwargs=run.env_kwargs or None,
            info_keys=(series,) if series else (),
        )


def _keep_fix(run: DemoRun, report: Any, base: Any, eval_start: int, label: str, fix: str) -> Any:
    """Record the fix ``report`` in ``run`` (and its fixed tree as a policy when it edited a
    node); returns the report's modification."""
    from msviper_gym.policy import TreePolicy

    run.fix = report
    mod = report.modification
    run.seeds["fix_seeds"] = [eval_start, eval_start + run.config.n_fix_episodes - 1]
    if mod.n_plus:
        run.policies["msviper_fixed"] = PolicyEntry(
            "msviper_fixed",
            label,
            TreePolicy.from_tree(report.tree, base.policy),
            tree=report.tree,
            source=f"MSVIPER's tree, {mod.n_plus} of {mod.n1} nodes edited by the {fix} fix",
        )
    return mod


def _detector_options(options: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in options.items() if k in ("stop_actions", "rule")}


def first_violated(result: Any) -> Any:
    """The property the demo repairs: the first of the spec, in file order, that the tree
    violates (``None`` when every property holds or none is decided as violated)."""
    from msviper_gym.verify import VIOLATED

    return next((r for r in result if r.status == VIOLATED), None)


def verify_and_repair(run: DemoRun) -> None:
    """Verify :attr:`DemoConfig.spec` on the MSVIPER tree, take the first violated property
    (:func:`first_violated`), draw its first witness, repair it with the ``verified-repair``
    modifier through :func:`~msviper_gym.fixes.fix_tree` (with every property that held, so
    none of them breaks; the other violated ones are left alone; the repair may assign only the
    env's action ids), verify every property again, and measure both trees on
    the held-out test episodes of the final stage (the results table's seeds, so "before" is
    the MSVIPER row). A spec that does not fit the tree (another layout) is noted and skipped.
    """
    from dataclasses import replace

    from msviper_gym.evaluation import evaluate
    from msviper_gym.fixes import fix_tree
    from msviper_gym.verify import SpecError, compile_for_tree, load_spec, verify
    from msviper_gym.verify.pictures import draw_witness

    c = run.config
    if c.spec is None:
        return
    path = spec_path(c.spec)
    tree = run.policies["msviper"].tree
    v: dict[str, Any] = {"spec": c.spec}
    run.verification = v
    if path is None:
        v["skipped"] = f"{c.spec} is not in this install (it ships with the project folder)"
        run.log(f"verify: {v['skipped']}")
        return
    spec = load_spec(path)
    try:
        compiled = compile_for_tree(tree, spec, actions=run.actions)
    except SpecError as exc:
        v["skipped"] = f"the spec does not fit the tree: {exc}"
        run.log(f"verify: {v['skipped']}")
        return
    before = verify(tree, compiled)
    v["before"] = before
    chosen = first_violated(before)
    if chosen is None:
        v["note"] = "every property holds (or none is decided as violated): nothing to repair"
        run.log(f"verify: {before.counts()}; nothing to repair")
        return
    prop = next(p for p in spec.properties if p.name == chosen.name)
    v["property"] = prop
    v["result_before"] = chosen
    witness = chosen.violations[0]
    v["witness"] = witness
    (run.out / "verify").mkdir(parents=True, exist_ok=True)
    v["witness_picture"] = draw_witness(witness, compiled, run.out / "verify" / "witness.png")
    # the repair's spec: the chosen property and every property that held, so that the repair
    # cannot break one that held (it re-verifies and repairs them too, and proves them all);
    # the other violated properties are left as they are
    kept = tuple(p for p in spec.properties if p.name == prop.name or before[p.name].holds)
    v["repair_spec"] = [p.name for p in kept]
    one = compile_for_tree(tree, replace(spec, properties=kept), actions=run.actions)
    report = fix_tree(tree, "verified-repair", actions=run.actions,
                      options={"spec": one, "allowed_actions": list(range(run.actions.n))})
    v["report"] = report
    after = verify(report.tree, compiled)
    v["after"] = after
    if not all(after[name].holds for name in v["repair_spec"]):  # the repair proves them
        raise DemoError(f"properties {v['repair_spec']} do not all hold after the repair")
    runs = {}
    for key, t in (("before", tree), ("after", report.tree)):
        runs[key] = evaluate(t, run.make_env, run.final_stage, c.n_test_episodes, c.test_seed,
                             max_steps=c.max_steps).summary
    v["measured"] = runs
    run.log(
        f"verify {chosen.name}: violated by {len(chosen.violating)} leaves; repaired with N+ "
        f"{report.modification.n_plus} of {report.modification.n1}; holds after; on "
        f"{run.final_stage} success {_pct(runs['before']['success_rate'])} → "
        f"{_pct(runs['after']['success_rate'])}, collision "
        f"{_pct(runs['before']['collision_rate'])} → {_pct(runs['after']['collision_rate'])}"
    )


def evaluate_policies(run: DemoRun, advance: Callable[[float], None] = lambda _: None) -> None:
    """Test every policy on every test stage with the held-out seeds (after checking that no
    training or selection episode of the distillers used one of them)."""
    from msviper_gym.evaluation import evaluate
    from msviper_gym.rollouts import RolloutEngine

    c = run.config
    test = test_seeds(c.seed, c.n_test_episodes)
    train, select = used_seeds(run.distillers)
    shared = (set(test) & train) | (set(test) & select)
    if shared:
        raise DemoError(f"test seeds {sorted(shared)[:5]} were used in distillation; change --seed")
    run.seeds.update(
        distillation_seed=c.seed,
        test_seeds=[test.start, test.stop - 1],
        trajectory_seed=c.test_seed,
        training_seeds_used=len(train),
        selection_seeds_used=len(select),
        training_seed_range=[min(train), max(train)] if train else None,
        selection_seed_range=[min(select), max(select)] if select else None,
        test_disjoint_from_training_and_selection=True,
    )
    parts = len(run.policies) * len(run.test_stages)
    series = run.env_demo.series
    with RolloutEngine("inprocess") as engine:
        for name, entry in run.policies.items():
            run.evaluations[name] = {}
            for stage in run.test_stages:
                ev = run.evaluations[name][stage] = evaluate(
                    entry.policy,
                    run.make_env,
                    stage,
                    c.n_test_episodes,
                    c.test_seed,
                    max_steps=c.max_steps,
                    engine=engine,
                    **({"info_keys": (series,)} if series else {}),
                )
                if series:  # its mean over every step of every test episode
                    ev.summary[series] = _step_mean(ev, series)
                advance(1.0 / parts)
    for name in run.policies:
        s = run.summary(name)
        run.log(
            f"{run.policies[name].label} on {run.final_stage}: reward/ts "
            f"{s['reward_per_timestep']:.3f}, success {_pct(s['success_rate'])}, "
            f"collision {_pct(s['collision_rate'])}"
            + (f", {series} {_num(s.get(series))}" if series else "")
        )


def _step_mean(result: Any, key: str) -> float | None:
    """The mean of the per-step ``info[key]`` over every step of every episode of ``result``
    (``None`` when no step reported it)."""
    import numpy as np

    values = [float(v) for ep in result.recordings for v in ep.extra.get("info", {}).get(key, [])
              if v is not None]
    return float(np.mean(values)) if values else None


def record_trajectories(run: DemoRun, advance: Callable[[float], None] = lambda _: None) -> None:
    """Run every policy once on the trajectory seed of the final stage and keep the path."""
    from msviper_gym.report import record_trajectory

    c = run.config
    series = run.env_demo.series
    for name, entry in run.policies.items():
        run.trajectories[name] = record_trajectory(
            entry.policy,
            c.env_id,
            run.final_stage,
            c.test_seed,
            name=entry.label,
            max_steps=c.max_steps,
            render_size=c.render_size,
            env_kwargs=run.env_kwargs or None,
            info_keys=(series,) if series else (),
        )
        advance(1.0 / len(run.policies))


#: The fix step of each :attr:`EnvDemo.fix` (what :func:`detect_and_fix` runs).
FIX_STEPS: dict[str, Callable[[DemoRun], None]] = {
    "freezing": fix_freezing,
    "vibration": fix_vibration,
}


@dataclass(frozen=True)
class Step:
    """One named step of the pipeline: ``run(demo_run)`` does it. ``cost(config, n_stages)``
    estimates its share of the work (in test-episode equivalents) for the progress bar's ETA. A
    step with ``reports_progress`` is called as ``run(demo_run, advance)`` and calls
    ``advance(fraction)`` as it goes (fractions of its own work, summing to 1)."""

    name: str
    run: Callable[..., None]
    cost: Callable[[DemoConfig, int], float]
    reports_progress: bool = False


# Work estimates for the ETA, in test-episode equivalents (one expert test episode took about
# 0.05 s in the measurement of DEFAULT_BUDGET; a distillation iteration about 15 of them).
def _distil_cost(final_only: bool) -> Callable[[DemoConfig, int], float]:
    def cost(c: DemoConfig, n_stages: int) -> float:
        m = c.n_trajectories or 10
        iterations = (c.budget // m) if c.budget else c.n_iter * (1 if final_only else n_stages)
        return iterations * (0.4 * (m + (c.n_eval_episodes or 20))
                             + (c.sample_size or 30_000) / 5000)

    return cost


def _evaluate_cost(c: DemoConfig, n_stages: int) -> float:
    return 3 * c.n_test_episodes * (n_stages if c.test_stages == "all" else 1)


#: The demo, in order (see the module docstring). A new step is one more line here.
PIPELINE: tuple[Step, ...] = (
    Step("load expert", load_expert, lambda c, n: 50.0),
    Step("distil SSVIPER", distil_ssviper, _distil_cost(final_only=True)),
    Step("distil MSVIPER", distil_msviper, _distil_cost(final_only=False)),
    Step("detect and fix", detect_and_fix,
         lambda c, n: c.n_fix_detection_episodes + 2.0 * c.n_fix_episodes),
    Step("verify and repair", verify_and_repair, lambda c, n: 2.0 * c.n_test_episodes),
    Step("evaluate", evaluate_policies, _evaluate_cost, reports_progress=True),
    Step("render trajectories", record_trajectories, lambda c, n: 10.0, reports_progress=True),
    Step("write report", write_report, lambda c, n: 40.0),
)


# ---------------------------------------------------------------------------- running
def prepare(
    config: DemoConfig, *, expert: Any = None, command: str = "", verbose: bool = True
) -> DemoRun:
    """Check the settings, the expert file and the output folder before any work, resolve the
    curriculum and create the folder. ``expert`` (an Expert, SB3 model or callable) replaces
    loading ``config.expert``."""
    from msviper_gym.experiments.curriculum import resolve_curriculum
    from msviper_gym.experiments.expert import resolve_expert_path
    from msviper_gym.report import prepare_output_dir

    config.validate()
    expert_path = resolve_expert_path(config.expert, expert, error=DemoError,
                                      env_id=config.env_id)
    scenarios = resolve_curriculum(config.env_id, config.curriculum, error=DemoError)
    _check_fix_scenario(config)
    out = prepare_output_dir(config.out, prefix="demo")
    run = DemoRun(config=config, out=out, expert_path=expert_path, command=command, verbose=verbose)
    run.scenarios = scenarios
    run.env_demo = env_demo(config.env_id)
    if expert is not None:
        from msviper_gym.experts import as_expert

        run.expert = as_expert(expert)
    return run


def _check_fix_scenario(config: DemoConfig) -> None:
    """The fix's stage must be a scenario of the env (checked before any work)."""
    from msviper_gym.errors import unknown_name_message
    from msviper_gym.registration import scenario_set

    if config.fix_scenario is None or env_demo(config.env_id).fix is None:
        return
    names = list(getattr(scenario_set(config.env_id), "names", None) or ())
    if names and config.fix_scenario not in names:
        raise DemoError(unknown_name_message(
            "fix_scenario", config.fix_scenario, names, context=f"of {config.env_id}"))


def run_demo(
    config: DemoConfig | None = None,
    *,
    expert: Any = None,
    command: str = "",
    verbose: bool = True,
    pipeline: Sequence[Step] = PIPELINE,
) -> DemoRun:
    """Run ``pipeline`` (default :data:`PIPELINE`) with ``config`` and return the run; the
    report is in ``run.out``. ``verbose`` shows a progress bar with an ETA and a line per step.
    """
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    run = prepare(config or DemoConfig(), expert=expert, command=command, verbose=verbose)
    console = Console()
    run.console = console
    c = run.config
    n_stages = len(run.scenarios)
    columns = (
        TextColumn("[bold]demo[/bold] {task.description}"),
        BarColumn(),
        TaskProgressColumn(),
        TextColumn("elapsed"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
    )
    run.log(
        f"demo of {c.env_id}: budget {c.budget} trajectories per method, {c.max_leaf_nodes} "
        f"leaves, N={c.n_iter or 'from the budget'} M={c.n_trajectories or 10} "
        f"n_s={c.sample_size or 30_000} n_cv={c.n_eval_episodes or 20} (our defaults), "
        f"{c.n_test_episodes} test episodes per stage "
        f"({c.test_stages} stages), seed {c.seed} (test seeds from {c.test_seed}); "
        f"report: {run.out}"
    )
    with Progress(*columns, console=console, disable=not verbose, transient=False) as progress:
        task = progress.add_task("", total=sum(s.cost(c, n_stages) for s in pipeline))
        for k, step in enumerate(pipeline):
            cost = step.cost(c, n_stages)
            progress.update(task, description=f"[{k + 1}/{len(pipeline)}] {step.name}")
            run.log(f"[bold]── {k + 1}/{len(pipeline)} {step.name}[/bold]")
            start_done = progress.tasks[0].completed
            t0 = time.perf_counter()
            if step.reports_progress:
                step.run(run, lambda fraction, w=cost: progress.advance(task, fraction * w))
            else:
                step.run(run)
            run.step_times[step.name] = time.perf_counter() - t0
            progress.update(task, completed=start_done + cost)
    run.wall_time = time.perf_counter() - run.started
    # the report's timings include everything but its own writing; rewrite metrics with the end
    from msviper_gym.report import write_json

    if (run.out / "metrics.json").is_file():
        write_json(run.out / "metrics.json", metrics_document(run))
    if verbose:
        console.print(f"demo finished in {_duration(run.wall_time)}; the report is")
        console.print(str(run.out / "README.md"), soft_wrap=True, highlight=False, markup=False)
    return run


# ---------------------------------------------------------------------------- helpers
def _pct(value: float | None) -> str:
    from msviper_gym.report import fmt

    return fmt(value, "percent")


def _num(value: float | None) -> str:
    from msviper_gym.report import fmt

    return fmt(value)


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.1f} min"
