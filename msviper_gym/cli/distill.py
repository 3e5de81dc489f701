"""``msviper distill`` and ``msviper evaluate``: distil an expert into a tree, measure a policy.

::

    msviper distill --env ID --expert ZIP --algo msviper|ssviper|viper|bc --out DIR
                    [--scenarios a,b,c] [--n-iter N] [--trajectories M] [--length L]
                    [--sample-size NS] [--eval-episodes K] [--max-depth D]
                    [--backend inprocess|process|ray] [--workers W] [--seed S] [--resume]
                    [--vecnormalize PKL] [--expert-algo PPO|A2C|DQN] [--trust-pickle] [--quiet]
    msviper evaluate POLICY --env ID [--scenario S] [--episodes K] [--seed S] [--json OUT]
                    [--max-steps T] [--vecnormalize PKL] [--trust-pickle] [--backend ...]
                    [--workers W]

``distill`` writes its run directory to ``--out`` (every iteration's samples and tree, the
history, ``best_tree.json``); ``--resume`` continues a killed run there. ``evaluate`` takes a tree
JSON file or an SB3 ``.zip`` and prints reward per timestep, success, collision, timeout,
episode time, freezing and oscillation rates; ``--json`` writes them with every episode.

Expert ``.zip`` and ``--vecnormalize`` files are read without unpickling anything (see
:mod:`msviper_gym.experts`); ``--trust-pickle`` lets SB3 unpickle them, which runs any code the
file holds: use it only for files you trust as you would trust code.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from msviper_gym.cli._types import non_negative_int, positive_int
from msviper_gym.errors import MsviperError

__all__ = ["CliDistillError", "register"]

# The names of msviper_gym.distill.PRESETS (kept here so building the parser stays light).
PRESET_NAMES = ("msviper", "ssviper", "viper", "viper-reference", "bc", "bc-aggregated")


#: Help of ``--trust-pickle`` (shared by every command that reads an expert file).
TRUST_HELP = (
    "allow unpickling the expert .zip and --vecnormalize files, which runs any code they hold; "
    "by default they are read without unpickling (JSON, weights-only torch, arrays), which "
    "loads SB3's own PPO/A2C/DQN policies; use this only for files you trust as code"
)


class CliDistillError(MsviperError, ValueError):
    """Bad command-line input for ``distill`` or ``evaluate``."""


def _scenario_list(text: str | None) -> list[str] | None:
    if text is None:
        return None
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise CliDistillError(f"--scenarios got {text!r}; expected names separated by commas")
    return names


def _name_list(text: str | None, option: str) -> list[str] | None:
    if text is None:
        return None
    names = [s.strip() for s in text.split(",")]
    if not all(names):
        raise CliDistillError(f"{option} got {text!r}; expected names separated by commas")
    return names


def _check_output_file(path: str) -> None:
    """Fail before any work when ``path`` cannot be written."""
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise CliDistillError(f"--json {path}: is a folder; expected a file name")
    if not folder.is_dir():
        raise CliDistillError(f"--json {path}: folder {str(folder)!r} does not exist")
    if not os.access(folder, os.W_OK) or (target.exists() and not os.access(target, os.W_OK)):
        raise CliDistillError(f"--json {path}: not writable")


def _check_run_dir(path: str) -> None:
    """Fail before any work, creating nothing, when ``--out`` cannot become a run directory."""
    target = Path(path)
    if target.exists() and not target.is_dir():
        raise CliDistillError(f"--out {path}: is a file; expected a run directory")
    folder = target
    while not folder.exists():  # the nearest existing folder must let us create the rest
        folder = folder.parent
    if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
        raise CliDistillError(f"--out {path}: {str(folder)!r} is not writable")


def _fmt(value: Any, percent: bool = False, digits: int = 3) -> str:
    if value is None:
        return "n/a"
    if percent:
        return f"{100 * value:.1f}%"
    return f"{value:.{digits}f}" if isinstance(value, float) else str(value)


# ---------------------------------------------------------------------------- distill
def _run_distill(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from msviper_gym.distill import make_distiller
    from msviper_gym.experts import load_expert

    _check_run_dir(args.out)  # an unusable --out fails before anything is loaded or created
    overrides: dict[str, Any] = {
        "run_dir": args.out,
        "backend": args.backend,
        "n_workers": args.workers,
        "seed": args.seed,
        "verbose": 0 if args.quiet else 1,
    }
    for key, value in (
        ("scenarios", _scenario_list(args.scenarios)),
        ("n_iter", args.n_iter),
        ("n_trajectories", args.trajectories),
        ("trajectory_length", args.length),
        ("sample_size", args.sample_size),
        ("n_eval_episodes", args.eval_episodes),
        ("max_depth", args.max_depth),
    ):
        if value is not None:
            overrides[key] = value
    distiller = make_distiller(args.algo, **overrides)
    expert = load_expert(
        args.expert,
        algo=args.expert_algo,
        vec_normalize=args.vecnormalize,
        trust=args.trust_pickle,
    )
    distiller.fit(
        expert,
        env_id=args.env,
        resume=args.resume,
        feature_names=_name_list(args.feature_names, "--feature-names"),
    )

    best = distiller.history_[distiller.best_index_]
    console = Console()
    table = Table(title=f"{args.algo} on {args.env}: selected iteration {distiller.best_index_}")
    for col in ("iter", "scenario", "samples", "nodes", "depth", "reward/ts", "mean reward"):
        table.add_column(col, justify="right")
    for row in distiller.history_:
        mark = " *" if row["iteration"] == distiller.best_index_ else ""
        table.add_row(
            f"{row['iteration']}{mark}",
            str(row["scenario"]),
            str(row["samples"]),
            str(row["nodes"]),
            str(row["depth"]),
            _fmt(row["reward_per_timestep"]),
            _fmt(row["mean_reward"], digits=2),
        )
    console.print(table)
    console.print(
        f"best tree: {best['nodes']} nodes, depth {best['depth']}, written to "
        f"{Path(args.out) / 'best_tree.json'}"
    )
    return 0


# ---------------------------------------------------------------------------- evaluate
def _run_evaluate(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from msviper_gym.evaluation import evaluate
    from msviper_gym.rollouts import env_factory

    if args.json is not None:
        _check_output_file(args.json)
    from msviper_gym.experts import Expert, load_policy
    from msviper_gym.rollouts import adapt_expert, probe_env

    policy = load_policy(args.policy, vec_normalize=args.vecnormalize, trust=args.trust_pickle)
    factory = env_factory(args.env)
    info = probe_env(factory, args.scenario, seed=args.seed)
    if isinstance(policy, Expert):  # trained on the unflattened observation: fed it so
        policy = adapt_expert(policy, info.observation_space)
    result = evaluate(
        policy,
        factory,
        args.scenario,
        args.episodes,
        args.seed,
        max_steps=args.max_steps,
        backend=args.backend,
        n_workers=args.workers,
        env_info=info,
    )
    s = result.summary
    unit = s.get("time_unit", "steps")
    table = Table(title=f"{Path(args.policy).name} on {args.env} ({args.scenario or 'default'})")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for name, value in (
        ("episodes", str(s["n_episodes"])),
        ("reward / timestep", _fmt(s["reward_per_timestep"])),
        ("mean episode reward", _fmt(s["mean_reward"], digits=2)),
        ("success", _fmt(s["success_rate"], percent=True)),
        ("collision", _fmt(s["collision_rate"], percent=True)),
        ("timeout", _fmt(s["timeout_rate"], percent=True)),
        (f"episode time ({unit})", _fmt(s["mean_episode_time"], digits=2)),
        ("freezing", _fmt(s["freezing_rate"], percent=True)),
        ("oscillation (timesteps)", _fmt(s["oscillation_rate"], percent=True)),
        ("oscillating episodes", _fmt(s["oscillating_episode_rate"], percent=True)),
        ("mean |Δω|", _fmt(s["mean_abs_delta_omega"])),
    ):
        table.add_row(name, value)
    Console().print(table)
    if args.json is not None:
        from msviper_gym.distill.dataset import atomic_write_bytes

        data = result.to_dict()
        data["info"].update(policy=str(args.policy), env=args.env)
        atomic_write_bytes(args.json, (json.dumps(data, indent=2) + "\n").encode())
    return 0


# ---------------------------------------------------------------------------- parsers
def register(subparsers: Any) -> None:
    """Add the ``distill`` and ``evaluate`` commands."""
    from msviper_gym.rollouts import BACKENDS

    p = subparsers.add_parser(
        "distill",
        help="distil an SB3 expert into a decision tree (MSVIPER, SSVIPER, VIPER, BC)",
        description="Distil an SB3 expert into a decision tree; the run directory --out keeps "
        "every iteration so that --resume continues an interrupted run.",
    )
    p.add_argument(
        "--env", required=True,
        help="Gymnasium env id (MSViper/Indoor-v0, CartPole-v1, ...) or a scenario-set file "
        "(envs/highway.toml)",
    )
    p.add_argument(
        "--feature-names",
        help="comma-separated names of the observation's features, for an env without a "
        "feature layout (default: the env's layout, else x[0], x[1], ...)",
    )
    p.add_argument("--expert", required=True, help="SB3 model .zip (PPO, A2C or DQN)")
    p.add_argument("--algo", choices=list(PRESET_NAMES), default="msviper", help="preset (msviper)")
    p.add_argument("--out", required=True, help="run directory")
    p.add_argument("--scenarios", help="comma-separated scenario list E (default: the curriculum)")
    p.add_argument("--n-iter", type=positive_int, help="iterations per scenario N")
    p.add_argument("--trajectories", type=positive_int, help="trajectories per iteration M")
    p.add_argument("--length", type=positive_int, help="trajectory length l_t")
    p.add_argument("--sample-size", type=positive_int, help="samples drawn per tree n_s")
    p.add_argument("--eval-episodes", type=positive_int, help="evaluation trials per candidate n_cv")
    p.add_argument("--max-depth", type=positive_int, help="CART max_depth")
    p.add_argument(
        "--backend", choices=list(BACKENDS), default="inprocess",
        help="where rollouts run (default inprocess); ray joins the cluster at RAY_ADDRESS or starts a "
        "local Ray that stops with this command, even after kill -9 (Linux; elsewhere run "
        "`ray stop` after a killed run)",
    )
    p.add_argument("--workers", type=positive_int, help="worker processes / Ray tasks")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--vecnormalize", help="VecNormalize statistics the expert was trained with")
    p.add_argument("--expert-algo", help="PPO, A2C or DQN (default: detected from the zip)")
    p.add_argument("--trust-pickle", action="store_true", help=TRUST_HELP)
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_run_distill)

    e = subparsers.add_parser(
        "evaluate",
        help="measure a tree or SB3 policy: reward/ts, success, collision, freezing, oscillation",
        description="Run a policy (tree .json or SB3 .zip) for some episodes and print metrics.",
    )
    e.add_argument("policy", help="tree .json or SB3 model .zip")
    e.add_argument("--env", required=True, help="Gymnasium env id or scenario-set file (.toml)")
    e.add_argument("--scenario", help="scenario name (default: the env's default)")
    e.add_argument("--episodes", type=positive_int, default=20)
    e.add_argument("--seed", type=non_negative_int, default=0)
    e.add_argument("--max-steps", type=positive_int, help="step cap (default: the env's horizon)")
    e.add_argument("--json", help="write the metrics and every episode to this JSON file")
    e.add_argument("--vecnormalize", help="VecNormalize statistics of an SB3 policy")
    e.add_argument("--trust-pickle", action="store_true", help=TRUST_HELP)
    e.add_argument("--backend", choices=list(BACKENDS), default="inprocess")
    e.add_argument("--workers", type=positive_int)
    e.set_defaults(func=_run_evaluate)
