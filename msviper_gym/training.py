"""Curriculum training of PPO experts (the paper's §IV-A).

The expert is trained in a succession of increasingly difficult scenario stages; the policy
learnt in one stage is the starting policy of the next. The stages and their order come from the
env family's scenario file (``[curriculum] order`` in ``envs/<family>.toml``); each stage gets its
own budget of environment steps.

A stage may also be a *mix* of scenarios, named ``"a+b+c"``: its training envs are dealt to the
scenarios in turn (env ``i`` runs scenario ``i mod k``), so one stage trains on all of them at
once (no forgetting of the earlier stages), and it is evaluated on each. Besides our own env
ids, ``env_id`` may be a scenario-set file (``envs/highway.toml``): each scenario is then that
file's stage, made and flattened by :class:`~msviper_gym.rollouts.ScenarioSetFactory`.

The algorithm is PPO (default) or DQN (``algo="dqn"``, with the settings highway-env's own
documentation trains on ``highway-fast-v0``: :data:`DEFAULT_DQN_KWARGS`); the training envs are
stepped in this process (``vec_env="dummy"``) or one worker process each (``"subproc"``, for
slow simulators such as highway-env).

Everything is stable-baselines3: ``DummyVecEnv``/``SubprocVecEnv`` for the vectorised training
envs (one process by default: on a 2-core machine the PPO update, not our simulators, is the
bottleneck), ``CheckpointCallback``
for checkpoints, ``EvalCallback`` for periodic evaluation. What we add is the stage loop, a rich
progress bar and a manifest that says how the expert was made::

    result = train_expert("MSViper/Indoor-v0", "experts/indoor", seed=0)
    result.model_path   # experts/indoor/expert.zip
    result.manifest     # command, seed, commit, wall time, per-stage metrics
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym

from msviper_gym._jsonio import write_json
from msviper_gym._provenance import command_line, git_commit, package_versions
from msviper_gym.errors import MsviperError, unknown_name_message
from msviper_gym.registration import scenario_set

__all__ = [
    "ALGORITHMS",
    "DEFAULT_DQN_KWARGS",
    "DEFAULT_PPO_KWARGS",
    "VEC_ENVS",
    "CurriculumStage",
    "TrainResult",
    "TrainingError",
    "curriculum_stages",
    "default_budgets",
    "train_expert",
]

#: PPO settings used when the caller gives none: small networks (the expert is shipped in the
#: repository), a large-ish rollout batch over several envs, a little entropy for exploration.
DEFAULT_PPO_KWARGS: dict[str, Any] = {
    "n_steps": 512,
    "batch_size": 256,
    "n_epochs": 5,
    "learning_rate": 3e-4,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.01,
    "policy_kwargs": {"net_arch": [64, 64]},
}

#: DQN settings used when the caller gives none: those highway-env's documentation trains
#: ``highway-fast-v0`` with (a 256x256 Q-network, a short discount, a small replay buffer, one
#: gradient step per transition).
DEFAULT_DQN_KWARGS: dict[str, Any] = {
    "learning_rate": 5e-4,
    "buffer_size": 15_000,
    "learning_starts": 200,
    "batch_size": 32,
    "gamma": 0.8,
    "train_freq": 1,
    "gradient_steps": -1,  # one update per transition, whatever the number of envs
    "target_update_interval": 50,
    "exploration_fraction": 0.7,
    "policy_kwargs": {"net_arch": [256, 256]},
}

#: The training algorithms :func:`train_expert` knows.
ALGORITHMS = ("ppo", "dqn")

#: How the training envs are stepped: in this process, or one worker process each.
VEC_ENVS = ("dummy", "subproc")

#: What joins the scenarios of a mixed stage (``"highway+merge"``).
MIX = "+"


class TrainingError(MsviperError, ValueError):
    """Bad training settings: an unknown stage, a non-positive budget, an unusable output dir."""


@dataclass(frozen=True)
class CurriculumStage:
    """One stage of the curriculum: train ``timesteps`` env steps in ``scenario`` (a mixed
    stage names several scenarios joined by ``+``, see :attr:`parts`)."""

    scenario: str
    timesteps: int

    @property
    def parts(self) -> list[str]:
        """The scenarios this stage trains in: one, or those of a mixed stage."""
        return self.scenario.split(MIX)

    def __post_init__(self) -> None:
        if self.timesteps <= 0:
            raise TrainingError(
                f"stage {self.scenario!r}: timesteps must be positive, got {self.timesteps}"
            )


@dataclass
class TrainResult:
    """What :func:`train_expert` produced."""

    model_path: Path
    manifest_path: Path
    manifest: dict[str, Any] = field(default_factory=dict)


def _scenario_set(env_id: str) -> Any:
    """The scenario set of a registered env, as the registry's ``scenario_file`` gives it."""
    scenarios = scenario_set(env_id)
    if scenarios is None:
        raise TrainingError(
            f"{env_id} names no scenario_file in msviper-gym's registry; curriculum training "
            "needs an env whose scenarios come from a scenario file"
        )
    return scenarios


def default_budgets(env_id: str) -> list[int]:
    """The per-stage budgets of the env's scenario file (``[curriculum] timesteps``)."""
    budgets = list(getattr(_scenario_set(env_id), "timesteps", ()))
    if not budgets:
        raise TrainingError(
            f"the scenario file of {env_id} gives no [curriculum] timesteps; pass budgets explicitly"
        )
    return budgets


def curriculum_stages(
    env_id: str,
    timesteps: int | Sequence[int] | Mapping[str, int],
    *,
    order: Sequence[str] | None = None,
) -> list[CurriculumStage]:
    """Build the stage list of an env's curriculum.

    Parameters
    ----------
    env_id:
        A registered env whose unwrapped env exposes its ``scenarios`` (a scenario set with
        ``curriculum`` and ``names``).
    timesteps:
        One budget for every stage, one per stage (in order), or a mapping scenario → budget.
    order:
        Stage order; defaults to the scenario file's curriculum. ``"a+b"`` is one stage that
        trains in scenarios ``a`` and ``b`` at once.
    """
    scenarios = _scenario_set(env_id)
    default_order, known = list(scenarios.curriculum), list(scenarios.names)
    order = list(order) if order is not None else default_order
    for name in order:
        for part in name.split(MIX):
            if part not in known:
                raise TrainingError(
                    unknown_name_message("scenario", part, known, context=f"for {env_id}")
                )
    if isinstance(timesteps, int):
        budgets = [timesteps] * len(order)
    elif isinstance(timesteps, Mapping):
        missing = [name for name in order if name not in timesteps]
        if missing:
            raise TrainingError(f"no budget given for stage(s) {missing}")
        budgets = [int(timesteps[name]) for name in order]
    else:
        budgets = [int(t) for t in timesteps]
        if len(budgets) != len(order):
            raise TrainingError(
                f"got {len(budgets)} budgets for {len(order)} stages {order}; give one per stage"
            )
    return [CurriculumStage(name, budget) for name, budget in zip(order, budgets, strict=True)]


def _check_out_dir(out_dir: Path) -> None:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / ".write-test"
        probe.write_text("ok")
        probe.unlink()
    except OSError as exc:
        raise TrainingError(f"cannot write to output directory {out_dir}: {exc.strerror}") from exc


def _progress_callback(total: int, label: str):
    """A stable-baselines3 callback that drives a rich progress bar with an ETA."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from stable_baselines3.common.callbacks import BaseCallback

    class RichProgress(BaseCallback):
        def _on_training_start(self) -> None:
            self._start = self.model.num_timesteps
            self._bar = Progress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                transient=False,
            )
            self._bar.start()
            self._task = self._bar.add_task(label, total=total)

        def _on_step(self) -> bool:
            self._bar.update(self._task, completed=self.model.num_timesteps - self._start)
            return True

        def _on_training_end(self) -> None:
            self._bar.update(self._task, completed=total)
            self._bar.stop()

    return RichProgress()


def train_expert(
    env_id: str,
    out_dir: str | os.PathLike[str],
    *,
    stages: Sequence[CurriculumStage] | None = None,
    timesteps: int | Sequence[int] | Mapping[str, int] = 200_000,
    n_envs: int = 8,
    seed: int = 0,
    ppo_kwargs: Mapping[str, Any] | None = None,
    eval_episodes: int = 50,
    eval_freq: int = 50_000,
    checkpoint_freq: int = 100_000,
    env_kwargs: Mapping[str, Any] | None = None,
    progress: bool = True,
    torch_threads: int | None = None,
    algo: str = "ppo",
    vec_env: str = "dummy",
) -> TrainResult:
    """Train a PPO (or DQN) expert over a curriculum and save it with its manifest.

    Parameters
    ----------
    env_id:
        A registered env with scenario stages (e.g. ``"MSViper/Indoor-v0"``), or the path of
        a scenario-set file (``"envs/highway.toml"``) whose stages are the scenarios.
    out_dir:
        Output directory: ``expert.zip``, ``manifest.json``, ``checkpoints/``, ``eval/``.
    stages:
        The curriculum; default :func:`curriculum_stages` of ``env_id`` with ``timesteps``.
    timesteps:
        Per-stage budget(s) used when ``stages`` is not given.
    n_envs:
        Parallel envs per stage (stepped as ``vec_env`` says). In a mixed stage env ``i`` runs
        the stage's scenario ``i mod k``.
    seed:
        Seeds PPO, the training envs (``seed + i``) and the evaluation envs.
    ppo_kwargs:
        Overrides of :data:`DEFAULT_PPO_KWARGS` (of :data:`DEFAULT_DQN_KWARGS` for DQN).
    eval_episodes, eval_freq:
        ``EvalCallback`` settings (``eval_freq`` in env steps, over all envs) and the number of
        episodes of the end-of-stage evaluation.
    checkpoint_freq:
        Save a checkpoint every this many env steps.
    env_kwargs:
        Extra keyword arguments for ``gym.make`` (besides ``scenario``).
    progress:
        Show a rich progress bar per stage.
    torch_threads:
        ``torch.set_num_threads`` during training (default: leave torch's setting).
    algo:
        ``"ppo"`` or ``"dqn"`` (:data:`ALGORITHMS`).
    vec_env:
        ``"dummy"`` (the envs stepped in this process) or ``"subproc"`` (one worker process
        per env: SB3's ``SubprocVecEnv``) (:data:`VEC_ENVS`).
    """
    import torch
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback
    from stable_baselines3.common.env_util import make_vec_env

    from msviper_gym.evaluation import evaluate, evaluate_trials, round_robin

    if algo not in ALGORITHMS:
        raise TrainingError(unknown_name_message("algorithm", algo, ALGORITHMS, context="for training"))
    if vec_env not in VEC_ENVS:
        raise TrainingError(unknown_name_message("vec_env", vec_env, VEC_ENVS, context="for training"))

    out = Path(out_dir)
    _check_out_dir(out)
    if stages is None:
        stages = curriculum_stages(env_id, timesteps)
    if not stages:
        raise TrainingError("the curriculum has no stages")
    if n_envs < 1:
        raise TrainingError(f"n_envs must be >= 1, got {n_envs}")
    defaults = DEFAULT_PPO_KWARGS if algo == "ppo" else DEFAULT_DQN_KWARGS
    settings = {**defaults, **(ppo_kwargs or {})}
    env_kwargs = dict(env_kwargs or {})
    make_env = _stage_env_maker(env_id, env_kwargs)
    if torch_threads is not None:
        torch.set_num_threads(torch_threads)

    manifest: dict[str, Any] = {
        "command": command_line(),
        "env_id": env_id,
        "seed": seed,
        "commit": git_commit(),
        "n_envs": n_envs,
        **({} if algo == "ppo" else {"algo": algo}),
        **({} if vec_env == "dummy" else {"vec_env": vec_env}),
        algo: settings,
        "env_kwargs": env_kwargs,
        "stages": [],
        "versions": package_versions(),
    }
    model: Any = None
    started = time.perf_counter()
    for index, stage in enumerate(stages):
        parts = stage.parts
        if make_env is None and len(parts) == 1 and vec_env == "dummy":
            stage_kwargs = {**env_kwargs, "scenario": stage.scenario}
            venv = make_vec_env(env_id, n_envs=n_envs, seed=seed + 1000 * index, env_kwargs=stage_kwargs)
            eval_env = make_vec_env(env_id, n_envs=1, seed=seed + 10_000 + index, env_kwargs=stage_kwargs)
        else:
            maker = make_env or _registered_env_maker(env_id, env_kwargs)
            venv = _vec_env(
                [_bind(maker, parts[i % len(parts)]) for i in range(n_envs)],
                seed + 1000 * index,
                vec_env,
            )
            eval_env = _vec_env([_bind(maker, part) for part in parts], seed + 10_000 + index, "dummy")
        if model is None:
            model = (PPO if algo == "ppo" else DQN)("MlpPolicy", venv, seed=seed, verbose=0, **settings)
        else:
            model.set_env(venv)
        stage_dir = out / "stages" / f"{index:02d}-{stage.scenario}"
        callbacks = [
            CheckpointCallback(
                save_freq=max(checkpoint_freq // n_envs, 1),
                save_path=str(out / "checkpoints"),
                name_prefix=f"{index:02d}-{stage.scenario}",
            ),
            EvalCallback(
                eval_env,
                n_eval_episodes=min(eval_episodes, 20),
                eval_freq=max(eval_freq // n_envs, 1),
                log_path=str(stage_dir),
                best_model_save_path=None,
                deterministic=True,
                verbose=0,
            ),
        ]
        if progress:
            callbacks.append(
                _progress_callback(stage.timesteps, f"stage {index + 1}/{len(stages)} {stage.scenario}")
            )
        stage_start = time.perf_counter()
        model.learn(
            total_timesteps=stage.timesteps,
            callback=CallbackList(callbacks),
            reset_num_timesteps=False,
        )
        train_time = time.perf_counter() - stage_start
        factory = make_env or (
            lambda scenario, _seed: gym.make(env_id, scenario=scenario, **env_kwargs)
        )
        entry: dict[str, Any] = {
            **asdict(stage),
            "train_seconds": round(train_time, 2),
            "total_timesteps": int(model.num_timesteps),
        }
        if len(parts) == 1:
            report = evaluate(
                model, factory, stage.scenario, n_episodes=eval_episodes, seed=seed + 20_000 + index
            )
            entry["evaluation"] = report.summary
        else:
            # episode k of each scenario is reset with seed + 20_000 + index + k, as for one
            trials = round_robin(parts, seed + 20_000 + index, range(eval_episodes * len(parts)))
            report = evaluate_trials(model, factory, trials)
            entry["evaluation"] = report.summary
            entry["evaluation_by_scenario"] = report.by_scenario()
        manifest["stages"].append(entry)
        venv.close()
        eval_env.close()
    assert model is not None
    model_path = out / "expert.zip"
    model.save(model_path)
    manifest["wall_seconds"] = round(time.perf_counter() - started, 2)
    manifest["model"] = model_path.name
    manifest_path = write_json(out / "manifest.json", manifest)
    return TrainResult(model_path=model_path, manifest_path=manifest_path, manifest=manifest)


def _stage_env_maker(env_id: str, env_kwargs: Mapping[str, Any]) -> Any:
    """``make(scenario, seed) -> Env`` for a scenario-set file (its stages, flattened), else
    ``None`` (a registered env is made by ``gym.make(env_id, scenario=...)``)."""
    from msviper_gym.scenario_sets import is_scenario_set_file

    if not is_scenario_set_file(env_id):
        return None
    if env_kwargs:
        raise TrainingError(
            f"env_kwargs {sorted(env_kwargs)} cannot be given for the scenario-set file {env_id}; "
            "put them in its [shared] table or its stages"
        )
    from msviper_gym.rollouts import ScenarioSetFactory

    return ScenarioSetFactory(env_id)


def _registered_env_maker(env_id: str, env_kwargs: Mapping[str, Any]) -> Any:
    kwargs = dict(env_kwargs)
    return lambda scenario, _seed: gym.make(env_id, scenario=scenario, **kwargs)


def _bind(maker: Any, scenario: str) -> Any:
    """A no-argument env constructor of ``scenario`` (picklable for worker processes)."""
    return lambda: maker(scenario, 0)


def _vec_env(makers: Sequence[Any], seed: int, kind: str) -> Any:
    """SB3's ``make_vec_env`` for per-env constructors: env ``i``'s action space seeded with
    ``seed + i``, each env in a ``Monitor``, the first reset seeded ``seed + i``."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    def wrapped(rank: int) -> Any:
        def _init() -> gym.Env:
            env = makers[rank]()
            env.action_space.seed(seed + rank)
            return Monitor(env)

        return _init

    cls = SubprocVecEnv if kind == "subproc" else DummyVecEnv
    venv = cls([wrapped(i) for i in range(len(makers))])
    venv.seed(seed)
    return venv
