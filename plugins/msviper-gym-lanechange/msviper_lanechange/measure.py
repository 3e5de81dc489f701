"""Before/after of the lanechange fix on a highway-env tree, with highway-env's own figures.

``msviper fix lanechange TREE --env envs/highway.toml --scenario highway --out fixed.json``
runs the pair through msviper-gym's fix pipeline and reports what msviper-gym measures for any
env. highway-env reports a crash as ``info["crashed"]`` (not the ``collision`` flag msviper-gym
reads) and the speed as ``info["speed"]``, and the lane-change oscillation rate is this
plugin's own measure, so this command measures those too::

    python -m msviper_lanechange.measure TREE --env envs/highway.toml --scenario highway \\
        --episodes 20 --seed 0 --eval-episodes 50 --eval-seed 1000 [--option window=3 ...] \\
        [--out fixed.json] [--json report.json]

It runs the detector on the detection episodes (seeds ``seed ..``), applies the modifier to a
copy of the tree through the pipeline's checks (:func:`msviper_gym.fixes.run_detector`,
:func:`msviper_gym.fixes.apply_modifier`), then runs both trees on the same held-out episodes
(seeds ``eval-seed ..``, which must not overlap the detection seeds) and prints, before and
after: the lane-change oscillation rate (share of steps), the share of episodes with an
oscillation, lane changes per episode, the crash rate, reward per timestep, mean speed, and
N1, N2, N+.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from msviper_lanechange import LaneChangeDetector, LaneChangeModifier, weaving_masks

__all__ = ["main", "measure_tree", "run"]


def measure_tree(
    tree: Any, factory: Any, scenario: str | None, seeds: Sequence[int], env_info: Any,
    mask_options: dict[str, int],
) -> dict[str, Any]:
    """Run ``tree`` once per seed and summarise the highway figures (see the module docstring)."""
    from msviper_gym.evaluation import evaluate

    run = evaluate(tree, factory, scenario, seeds=list(seeds), env_info=env_info,
                   info_keys=("crashed", "speed"))
    steps = osc_steps = osc_eps = lane = crashed = 0
    reward = 0.0
    speeds: list[float] = []
    lane_ids = (mask_options["lane_left"], mask_options["lane_right"])
    for ep in run.recordings:
        acts = np.asarray(ep.actions, dtype=np.int64)
        osc, _ = weaving_masks(acts, **mask_options)
        steps += ep.length
        osc_steps += int(osc.sum())
        osc_eps += int(osc.any())
        lane += int(np.isin(acts, lane_ids).sum())
        info = ep.extra.get("info", {})
        crashed += int(any(bool(c) for c in info.get("crashed", []) if c is not None))
        speeds += [float(s) for s in info.get("speed", []) if s is not None]
        reward += float(np.sum(ep.rewards))
    n = len(run.recordings)
    return {
        "episodes": n,
        "steps": steps,
        "lane_change_oscillation_rate": osc_steps / steps if steps else None,
        "oscillating_episode_rate": osc_eps / n if n else None,
        "lane_changes_per_episode": lane / n if n else None,
        "crash_rate": crashed / n if n else None,
        "reward_per_timestep": reward / steps if steps else None,
        "mean_speed": float(np.mean(speeds)) if speeds else None,
        "mean_episode_length": steps / n if n else None,
    }


def run(
    tree: Any, env: str, scenario: str | None, *, episodes: int, seed: int, eval_episodes: int,
    eval_seed: int, options: dict[str, Any] | None = None,
) -> tuple[dict[str, Any], Any]:
    """Detect, fix and measure; returns ``(report, modification)``."""
    from msviper_gym.fixes import apply_modifier, check_action_options, run_detector
    from msviper_gym.plugins import DetectionContext, check_options
    from msviper_gym.rollouts import env_factory, probe_env

    detector, modifier = LaneChangeDetector(), LaneChangeModifier()
    options = check_options(dict(options or {}), detector, modifier)
    detection = [seed + k for k in range(episodes)]
    evaluation = [eval_seed + k for k in range(eval_episodes)]
    if set(detection) & set(evaluation):
        raise SystemExit(
            f"error: evaluation seeds {evaluation[0]}..{evaluation[-1]} overlap the detection "
            f"seeds {detection[0]}..{detection[-1]}; choose an --eval-seed outside them"
        )
    factory = env_factory(env)
    info = probe_env(factory, scenario, seed=seed)
    names = info.action_names or ()
    options = check_action_options(options, detector, modifier, n_actions=info.n_actions,
                                   names=names, where=env)
    context = DetectionContext.for_tree(
        tree, make_env=factory, scenario=scenario, n_episodes=episodes, seed=seed,
        options=options,
    )
    findings = run_detector(detector, context)
    change = apply_modifier(modifier, findings, context, n_env_actions=info.n_actions)
    mask = {k: int(findings.summary[k]) for k in ("window", "count", "lane_left", "lane_right")}
    before = measure_tree(tree, factory, scenario, evaluation, info, mask)
    after = measure_tree(change.tree, factory, scenario, evaluation, info, mask)
    report = {
        "env": env, "scenario": scenario, "options": options,
        "detection_seeds": [detection[0], detection[-1]],
        "evaluation_seeds": [evaluation[0], evaluation[-1]],
        "detection": findings.summary, "nodes_found": list(findings.nodes),
        "N1": change.n1, "N2": change.n2, "N+": change.n_plus,
        "notes": change.notes, "before": before, "after": after,
    }
    return report, change


def _fmt(value: Any, percent: bool = False) -> str:
    if value is None:
        return "n/a"
    return f"{100 * value:.1f}%" if percent else f"{value:.3f}"


def _parse_option(text: str) -> tuple[str, Any]:
    key, sep, raw = text.partition("=")
    if not sep:
        raise SystemExit(f"error: --option {text!r}: expected KEY=VALUE")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return key, value


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (see the module docstring)."""
    p = argparse.ArgumentParser(prog="python -m msviper_lanechange.measure",
                                description="Before/after of the lanechange fix on a highway tree.")
    p.add_argument("tree", help="the tree .json")
    p.add_argument("--env", required=True, help="env id or scenario-set file")
    p.add_argument("--scenario", default=None)
    p.add_argument("--episodes", type=int, default=20, help="detection episodes")
    p.add_argument("--seed", type=int, default=0, help="first detection seed")
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--eval-seed", type=int, default=1000)
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--out", default=None, help="write the fixed tree here")
    p.add_argument("--json", default=None, help="write the report here")
    args = p.parse_args(argv)
    from msviper_gym.tree import DecisionTree

    tree = DecisionTree.load(args.tree)
    report, change = run(
        tree, args.env, args.scenario, episodes=args.episodes, seed=args.seed,
        eval_episodes=args.eval_episodes, eval_seed=args.eval_seed,
        options=dict(_parse_option(o) for o in args.option),
    )
    b, a = report["before"], report["after"]
    print(f"lanechange on {args.tree} in {args.env} ({args.scenario}); detection seeds "
          f"{args.seed}..{args.seed + args.episodes - 1}, held-out seeds "
          f"{args.eval_seed}..{args.eval_seed + args.eval_episodes - 1}")
    print(f"flagged leaves {len(report['nodes_found'])}; N1 {report['N1']}, N2 {report['N2']}, "
          f"N+ {report['N+']}")
    print(f"{'':<32}{'before':>10}{'after':>10}")
    for key, label, pct in (
        ("lane_change_oscillation_rate", "lane-change oscillation (steps)", True),
        ("oscillating_episode_rate", "episodes with an oscillation", True),
        ("lane_changes_per_episode", "lane changes / episode", False),
        ("crash_rate", "crash rate", True),
        ("reward_per_timestep", "reward / timestep", False),
        ("mean_speed", "mean speed (m/s)", False),
        ("mean_episode_length", "episode length (steps)", False),
    ):
        print(f"{label:<32}{_fmt(b[key], pct):>10}{_fmt(a[key], pct):>10}")
    if args.out:
        change.tree.save(args.out)
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
