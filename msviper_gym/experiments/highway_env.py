"""highway-env's scenarios as the highway experiment and the highway expert measure them.

highway-env reports a crash as ``info["crashed"]`` and the ego vehicle's speed as
``info["speed"]`` (m/s) at every step; msviper-gym's evaluation runner reads a collision from
``info["collision"]`` and per-episode values from the keys an env declares in
``metadata["episode_info_keys"]``. :class:`DrivingInfo` bridges the two, and
:class:`HighwayFactory` makes the stages of a highway scenario-set file (``envs/highway.toml``)
with it, so every measurement (the distiller's selection, the tests, the expert's evaluation)
has a collision rate and a mean speed::

    factory = HighwayFactory("envs/highway.toml")
    result = evaluate_trials(model, factory, trials_of("merge", range(20)))
    result.summary["collision_rate"], result.summary["mean_mean_speed"]

:func:`measure_scenarios` is the per-scenario evaluation the expert's manifest and the
experiment's tables report: reward per timestep, collision rate and mean speed on explicit
(held-out) seeds, one scenario after another, on one rollout engine.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym

from msviper_gym.rollouts import ScenarioSetFactory

__all__ = [
    "HIGHWAY_FILE",
    "KEPT",
    "DrivingInfo",
    "HighwayFactory",
    "highway_file",
    "measure_scenarios",
]

#: The scenario-set file of the highway family (shipped in ``envs/``).
HIGHWAY_FILE = "highway.toml"

#: The summary entries kept from every measurement.
KEPT = ("n_episodes", "reward_per_timestep", "mean_reward", "mean_length", "collision_rate",
        "mean_speed")


class DrivingInfo(gym.Wrapper):
    """Adds ``info["collision"]`` (highway-env's ``crashed``) and ``info["mean_speed"]`` (the
    mean of ``info["speed"]`` over the episode's steps so far, m/s), and declares
    ``mean_speed`` a per-episode info key."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.metadata = {**dict(env.metadata or {}), "episode_info_keys": ("mean_speed",)}
        self._speed_sum = 0.0
        self._steps = 0

    @property
    def original_observation_space(self) -> Any:
        """The unflattened observation space (of the flattening wrapper inside)."""
        return self.env.original_observation_space

    @property
    def feature_layout(self) -> Any:
        """The flat observation's feature layout (of the flattening wrapper inside)."""
        return getattr(self.env, "feature_layout", None)

    def reset(self, **kwargs: Any) -> Any:
        self._speed_sum, self._steps = 0.0, 0
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        info["collision"] = bool(info.get("crashed", False))
        if "speed" in info:
            self._speed_sum += float(info["speed"])
            self._steps += 1
        info["mean_speed"] = self._speed_sum / self._steps if self._steps else None
        return obs, reward, terminated, truncated, info


class HighwayFactory(ScenarioSetFactory):
    """:class:`~msviper_gym.rollouts.ScenarioSetFactory` whose envs are wrapped in
    :class:`DrivingInfo` (picklable, for the process and Ray backends)."""

    def __call__(self, scenario: str | None, seed: int) -> gym.Env:
        return DrivingInfo(super().__call__(scenario, seed))


def highway_file(path: str | None = None) -> str:
    """The scenario-set file to use: ``path`` when it exists, else the shipped file of the
    same name (``envs/highway.toml`` of the installed package)."""
    from msviper_gym import resources

    if path is not None and Path(path).is_file():
        return str(path)
    name = Path(path).name if path is not None else HIGHWAY_FILE
    return str(resources.scenario_path(name))


def _kept(summary: Mapping[str, Any]) -> dict[str, Any]:
    out = {k: summary.get(k) for k in KEPT if k != "mean_speed"}
    out["mean_speed"] = summary.get("mean_mean_speed")
    return out


def measure_scenarios(
    policy: Any,
    factory: HighwayFactory,
    scenarios: Sequence[str],
    seeds: Sequence[int],
    *,
    engine: Any = None,
    keep_rows: bool = True,
) -> dict[str, dict[str, Any]]:
    """Run ``policy`` on ``seeds`` in each of ``scenarios``
    (:func:`~msviper_gym.evaluation.evaluate_trials`) and return, per scenario, the kept
    summary (:data:`KEPT`) and, with ``keep_rows``, every episode's row (``episodes``)."""
    from msviper_gym.evaluation import evaluate_trials, trials_of

    out: dict[str, dict[str, Any]] = {}
    for scenario in scenarios:
        result = evaluate_trials(policy, factory, trials_of(scenario, seeds), engine=engine)
        entry = _kept(result.summary)
        if keep_rows:
            entry["episodes"] = [
                {k: row.get(k) for k in ("seed", "length", "reward", "collision", "mean_speed")}
                for row in result.episodes
            ]
        out[scenario] = entry
    return out


# ---------------------------------------------------------------------------- the expert
def evaluate_expert(
    expert_dir: str | Path,
    *,
    n_episodes: int = 50,
    env_file: str | None = None,
    backend: str = "process",
    n_workers: int = 4,
    command: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Measure the expert in ``expert_dir`` (``expert.zip``) on ``n_episodes`` held-out
    episodes of every scenario of ``env_file`` (default: the manifest's ``env_id``) and add
    the result to its ``manifest.json`` as ``heldout_evaluation``: per scenario reward per
    timestep, collision rate and mean speed, the seeds (``msviper_gym.seeds.test_seeds(0,
    n_episodes)``, none of which the training reset an env with), the command and the time."""
    import json
    import time

    from msviper_gym._jsonio import write_json
    from msviper_gym._provenance import command_line
    from msviper_gym.experts import load_expert
    from msviper_gym.rollouts import RolloutEngine
    from msviper_gym.seeds import test_seeds

    folder = Path(expert_dir)
    manifest_path = folder / "manifest.json"
    manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
    env_path = highway_file(env_file or manifest["env_id"])
    factory = HighwayFactory(env_path)
    seeds = test_seeds(0, n_episodes)
    expert = load_expert(folder / "expert.zip")
    started = time.perf_counter()
    with RolloutEngine(backend, n_workers) as engine:
        by_scenario = measure_scenarios(expert, factory, factory.scenario_names(), seeds,
                                        engine=engine, keep_rows=False)
    manifest["heldout_evaluation"] = {
        "command": list(command) if command is not None else command_line(),
        "seeds": f"msviper_gym.seeds.test_seeds(0, {n_episodes}) = "
                 f"[{seeds.start}, {seeds.stop})",
        "n_episodes_per_scenario": n_episodes,
        "wall_seconds": round(time.perf_counter() - started, 1),
        "by_scenario": by_scenario,
    }
    write_json(manifest_path, manifest)
    return manifest["heldout_evaluation"]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m msviper_gym.experiments.highway_env EXPERT_DIR [--episodes N]``: add the
    held-out per-scenario evaluation to a highway expert's manifest and print it."""
    import argparse
    import json

    parser = argparse.ArgumentParser(prog="python -m msviper_gym.experiments.highway_env",
                                     description=main.__doc__)
    parser.add_argument("expert_dir")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--env", default=None, help="scenario-set file (default: the manifest's)")
    parser.add_argument("--backend", default="process")
    parser.add_argument("--n-workers", type=int, default=4)
    words = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(words)
    result = evaluate_expert(args.expert_dir, n_episodes=args.episodes, env_file=args.env,
                             backend=args.backend, n_workers=args.n_workers,
                             command=["python", "-m", parser.prog.split()[-1], *words])
    print(json.dumps(result["by_scenario"], indent=1))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
