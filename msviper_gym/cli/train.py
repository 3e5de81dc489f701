"""``msviper train``: curriculum PPO training of an expert (see :mod:`msviper_gym.training`)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from msviper_gym.actions import ACTION_SETS
from msviper_gym.cli._types import non_negative_int, positive_int
from msviper_gym.errors import MsviperError


class CliTrainError(MsviperError, ValueError):
    """Bad command-line input for ``msviper train``."""


def _budgets(text: str) -> int | list[int] | dict[str, int]:
    """Parse ``200000``, ``100000,200000,...`` or ``empty=100000,static=200000``."""
    try:
        if "=" in text:
            pairs = (item.split("=", 1) for item in text.split(","))
            return {name.strip(): int(value) for name, value in pairs}
        if "," in text:
            return [int(value) for value in text.split(",")]
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected N, N1,N2,... or stage=N,...; got {text!r}"
        ) from None


def _non_negative_float(text: str) -> float:
    """A finite float >= 0 (the entropy coefficient)."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (value >= 0.0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    """An integer >= 1 (a thread count)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def _rate(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.0%}"


def register(subparsers: Any) -> None:
    """Add ``msviper train``."""
    parser = subparsers.add_parser(
        "train",
        help="train a PPO expert over an env's curriculum",
        description=(
            "Train a stable-baselines3 PPO expert in the env's curriculum stages, each stage "
            "starting from the previous stage's policy; writes expert.zip and manifest.json."
        ),
    )
    parser.add_argument(
        "--env", required=True,
        help="registered env id, e.g. MSViper/Indoor-v0, or a scenario-set file, e.g. envs/highway.toml",
    )
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument(
        "--timesteps",
        type=_budgets,
        default=None,
        help="per-stage budget: N for all, N1,N2,... in order, or stage=N,... "
        "(default: the scenario file's [curriculum] timesteps)",
    )
    parser.add_argument(
        "--stages", default=None,
        help="comma-separated stage order (default: the curriculum); a+b+c is one stage that "
        "trains in several scenarios at once, the envs dealt to them in turn",
    )
    parser.add_argument("--n-envs", type=positive_int, default=8, help="parallel envs (default 8)")
    parser.add_argument(
        "--algo", choices=["ppo", "dqn"], default="ppo",
        help="ppo (default) or dqn (highway-env's documented DQN settings)",
    )
    parser.add_argument(
        "--vec-env", choices=["dummy", "subproc"], default="dummy",
        help="step the envs in this process (dummy, default) or one worker process each (subproc)",
    )
    parser.add_argument(
        "--eval-freq", type=positive_int, default=50_000,
        help="env steps between the periodic evaluations (default 50000)",
    )
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument(
        "--eval-episodes", type=positive_int, default=100, help="end-of-stage evaluation episodes"
    )
    parser.add_argument(
        "--overwrite", action="store_true", help="replace an expert.zip already in --out"
    )
    parser.add_argument(
        "--action-set", choices=list(ACTION_SETS), default=None,
        help="the env's action table (default: the env's, expanded)",
    )
    parser.add_argument(
        "--ent-coef",
        type=_non_negative_float,
        default=None,
        help="PPO entropy coefficient (default 0.01; 0 gives a sharper, more decisive expert)",
    )
    parser.add_argument(
        "--torch-threads",
        type=_positive_int,
        default=None,
        help="torch threads during training (default: torch's own; 1 avoids thrashing on a "
        "machine whose cores are busy)",
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    parser.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from msviper_gym.training import curriculum_stages, default_budgets, train_expert

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CliTrainError(f"--out {args.out}: is a file; expected an output directory")
    if (out / "expert.zip").exists() and not args.overwrite:
        raise CliTrainError(
            f"--out {args.out} already holds an expert.zip; pass --overwrite to replace it, or "
            "choose another directory"
        )
    order = args.stages.split(",") if args.stages else None
    budgets = args.timesteps if args.timesteps is not None else default_budgets(args.env)
    stages = curriculum_stages(args.env, budgets, order=order)
    env_kwargs = {"action_set": args.action_set} if args.action_set else {}
    result = train_expert(
        args.env,
        args.out,
        stages=stages,
        n_envs=args.n_envs,
        seed=args.seed,
        eval_episodes=args.eval_episodes,
        env_kwargs=env_kwargs,
        ppo_kwargs={"ent_coef": args.ent_coef} if args.ent_coef is not None else None,
        progress=not args.no_progress,
        torch_threads=args.torch_threads,
        algo=args.algo,
        vec_env=args.vec_env,
        eval_freq=args.eval_freq,
    )
    for stage in result.manifest["stages"]:
        summary = stage["evaluation"]
        # an env without a collision flag (MSViper/Terrain-v0) has no collision rate, one
        # without a success flag (highway-env) no success rate
        print(
            f"{stage['scenario']:>12}: {stage['timesteps']:>9} steps  "
            f"success {_rate(summary.get('success_rate'))}  "
            f"collision {_rate(summary.get('collision_rate'))}  "
            f"reward/ts {summary['reward_per_timestep']:.3f}"
        )
    print(f"expert: {result.model_path}\nmanifest: {result.manifest_path}")
    print(json.dumps({"wall_seconds": result.manifest["wall_seconds"]}))
    return 0
