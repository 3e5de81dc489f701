"""The Table I policies of this report on the earlier stages, not only the final one.

Run from the repository root, after the Table I run::

    OMP_NUM_THREADS=1 .venv/bin/python reports/table1/findfollow/stages.py [N [SEED,SEED,..]]

Table I tests every policy on ``follow`` only, which starts each episode behind the person, so
it never asks a policy to leave its room or find anyone. This script tests the expert and the
selected tree of every method and seed (``trees/seed<S>-<method>.json``, else the run
directory's ``best_tree.json``) on the held-out test seeds of that seed
(``msviper_gym.seeds.test_seeds``, disjoint from every training and selection episode) in each
stage before the final one (``exit``, ``find``), N episodes each (default 30), in the env's
default settings (each stage's own time limit). Seeds already in ``stages.json`` are kept, so
it can run seed by seed; ``stages.md`` is rewritten from all of them.
"""

import json
import sys
from pathlib import Path

import numpy as np

from msviper_gym.evaluation import evaluate
from msviper_gym.experiments.table1 import LABELS, METHODS
from msviper_gym.experts import load_expert
from msviper_gym.report import markdown_table
from msviper_gym.rollouts import GymEnvFactory
from msviper_gym.seeds import test_seeds
from msviper_gym.tree import DecisionTree

HERE = Path(__file__).resolve().parent
ENV_ID, EXPERT = "MSViper/FindFollow-v0", Path("experts/findfollow/expert.zip")
STAGES = ("exit", "find")
KEEP = ("success_rate", "collision_rate", "timeout_rate", "reward_per_timestep",
        "mean_episode_time")
N = int(sys.argv[1]) if len(sys.argv) > 1 else 30
SEEDS = [int(s) for s in sys.argv[2].split(",")] if len(sys.argv) > 2 else [0, 1, 2]


def tree(seed: int, method: str) -> DecisionTree:
    shipped = HERE / "trees" / f"seed{seed}-{method}.json"
    return DecisionTree.load(shipped if shipped.is_file()
                             else HERE / "runs" / f"seed{seed}-{method}" / "best_tree.json")


path = HERE / "stages.json"
out = json.loads(path.read_text()) if path.is_file() else {"per_seed": {}}
if out.get("n_episodes", N) != N:
    sys.exit(f"stages.json holds {out['n_episodes']} episodes per stage, not {N}")
out.update(n_episodes=N, stages=list(STAGES), env_id=ENV_ID, expert=str(EXPERT))
factory = GymEnvFactory(ENV_ID)
expert = load_expert(EXPERT)
for seed in SEEDS:
    start = test_seeds(seed, N).start
    row: dict = {}
    for name in ("expert", *METHODS):
        policy = expert if name == "expert" else tree(seed, name)
        row[name] = {}
        for stage in STAGES:
            s = evaluate(policy, factory, stage, N, start).summary
            row[name][stage] = {k: s.get(k) for k in KEEP}
        print(seed, name, {st: round(v["success_rate"], 2) for st, v in row[name].items()},
              flush=True)
    out["per_seed"][str(seed)] = row
    path.write_text(json.dumps(out, indent=1))

seeds = sorted(out["per_seed"], key=int)
table = []
for name in ("expert", *METHODS):
    cells = [LABELS[name]]
    for stage in STAGES:
        v = [out["per_seed"][s][name][stage] for s in seeds]
        succ = [x["success_rate"] for x in v]
        coll = np.mean([x["collision_rate"] for x in v])
        timeout = np.mean([x["timeout_rate"] for x in v])
        cells += [f"{np.mean(succ):.0%} ({min(succ):.0%}–{max(succ):.0%})", f"{coll:.0%}",
                  f"{timeout:.0%}"]
    table.append(cells)
text = [
    f"# The earlier stages: {N} held-out episodes per stage and seed", "",
    "Written by `stages.py` (see its docstring): the expert and the selected Table I tree of "
    f"every method, seeds {', '.join(seeds)}, on the stages Table I does not test. Success: "
    "mean over seeds (lowest–highest seed); collision and timeout: mean rates over seeds.", "",
    markdown_table(["policy", *[f"`{s}` {k}" for s in STAGES
                                for k in ("success", "collision", "timeout")]], table), "",
]
(HERE / "stages.md").write_text("\n".join(text))
print((HERE / "stages.md").read_text())
