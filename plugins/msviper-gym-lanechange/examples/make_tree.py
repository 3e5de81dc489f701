"""How the example trees were made: trees to measure the plugin on, not good drivers.

``dqn4k_tree.json``: a DQN (highway-env's documented settings: 256x256 Q-network, discount 0.8,
one gradient step per transition) trained for 4,000 steps on the ``highway`` stage of
``envs/highway.toml`` (highway-fast-v0, Kinematics 5x5, DiscreteMetaAction), then distilled on
that stage by DAgger (3 iterations of 12 trajectories, at most 64 leaves, seed 0) into a
53-node tree. Here it took 630 s to train and 359 s to distil with both cores shared by other
jobs (load average ~20)::

    OMP_NUM_THREADS=1 python plugins/msviper-gym-lanechange/examples/make_tree.py OUT_DIR

``highway_expert_tree.json``: the same distillation (57 nodes, the first iteration's tree
selected) from the shipped highway expert, a DQN trained over all four scenarios
(``experts/highway/``), in 440 s::

    OMP_NUM_THREADS=1 python plugins/msviper-gym-lanechange/examples/make_tree.py OUT_DIR \\
        experts/highway/expert.zip
"""

from __future__ import annotations

import sys
from pathlib import Path


def distil(expert: str, out: Path) -> None:
    """DAgger on the highway stage: 3 iterations of 12 trajectories, at most 64 leaves."""
    from msviper_gym.distill import Distiller

    d = Distiller(scenarios=["highway"], n_iter=3, n_trajectories=12, rollout_policy="student",
                  max_leaf_nodes=64, n_eval_episodes=4, sample_size=None, seed=0, verbose=1)
    d.fit(expert, env_id="envs/highway.toml")
    d.tree_.save(out)


def main(out: str, expert: str | None = None) -> None:
    import torch
    from stable_baselines3 import DQN

    from msviper_gym.rollouts import ScenarioSetFactory

    torch.set_num_threads(1)
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    if expert is not None:
        distil(expert, out_dir / "highway_expert_tree.json")
        return
    env = ScenarioSetFactory("envs/highway.toml")("highway", 0)
    model = DQN("MlpPolicy", env, policy_kwargs=dict(net_arch=[256, 256]), learning_rate=5e-4,
                buffer_size=15000, learning_starts=200, batch_size=32, gamma=0.8, train_freq=1,
                gradient_steps=1, target_update_interval=50, exploration_fraction=0.7, seed=0)
    model.learn(total_timesteps=4000)
    model.save(out_dir / "dqn_highway.zip")
    distil(str(out_dir / "dqn_highway.zip"), out_dir / "dqn4k_tree.json")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/lanechange-dev", *sys.argv[2:3])
