"""Dict observations: an SB3 expert trained on a Dict (MultiInputPolicy) is distilled on the
flattened vector, the features named after the Dict's keys; a Dict holding a part a tree cannot
read (Text, Sequence, Graph) is a one-line error before any rollout."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from msviper_gym.distill import Distiller
from msviper_gym.errors import SpaceMismatchError
from msviper_gym.experts import SB3Expert, as_expert, load_expert
from msviper_gym.rollouts import FlatInputExpert, GymEnvFactory, adapt_expert, collect
from msviper_gym.wrappers.flatten import FlatObservation, dict_layout, flat_space

FLAT_NAMES = ["mode[0]", "mode[1]", "mode[2]", "pos[0]", "pos[1]"]


class SignEnv(gym.Env):
    """A Dict observation, ``pos`` (Box(2)) and ``mode`` (Discrete(3)); reward 1 when the action
    is the sign of ``pos[0]`` (0 negative, 1 positive), flipped in mode 2."""

    observation_space = spaces.Dict(
        {"pos": spaces.Box(-1.0, 1.0, (2,), np.float32), "mode": spaces.Discrete(3)}
    )
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def _obs(self):
        self.pos = self.np_random.uniform(-1, 1, 2).astype(np.float32)
        self.mode = int(self.np_random.integers(3))
        return {"pos": self.pos, "mode": self.mode}

    def step(self, action):
        right = int(self.pos[0] > 0) ^ int(self.mode == 2)
        reward = float(int(action) == right)
        self.t += 1
        return self._obs(), reward, False, self.t >= 20, {}


def _unreadable(sub):
    class Env(SignEnv):
        observation_space = spaces.Dict({"pos": spaces.Box(-1.0, 1.0, (2,)), "extra": sub})

    return Env


UNREADABLE = {
    "Text": spaces.Text(8),
    "Sequence": spaces.Sequence(spaces.Box(-1.0, 1.0, (2,))),
    "Graph": spaces.Graph(spaces.Box(-1.0, 1.0, (2,)), spaces.Discrete(2)),
}
for _name, _sub in (("Sign", None), *UNREADABLE.items()):
    _id = f"DictObsTest/{_name}-v0"
    if _id not in gym.registry:
        gym.register(_id, entry_point=SignEnv if _sub is None else _unreadable(_sub),
                     max_episode_steps=20)


@pytest.fixture(scope="module")
def ppo(tmp_path_factory):
    """A PPO MultiInputPolicy trained briefly on SignEnv (seeded), and its saved .zip."""
    import torch
    from stable_baselines3 import PPO

    torch.manual_seed(0)
    model = PPO("MultiInputPolicy", SignEnv(), seed=0, device="cpu", n_steps=256, batch_size=64,
                n_epochs=4, learning_rate=3e-3, policy_kwargs={"net_arch": [32]})
    model.learn(2048)
    path = tmp_path_factory.mktemp("ppo") / "dict_ppo.zip"
    model.save(path)
    return model, path


# ---------------------------------------------------------------------------- names
def test_dict_features_are_named_after_the_keys() -> None:
    space = spaces.Dict({
        "pos": spaces.Box(-1, 1, (2, 2)), "mode": spaces.Discrete(3),
        "arm": spaces.Dict({"joint": spaces.Box(-1, 1, (2,)), "grip": spaces.MultiBinary(1)}),
    })
    layout = dict_layout(space)
    assert len(layout) == int(spaces.flatdim(space)) == 4 + 3 + 3
    # Gymnasium's (sorted) key order, the order spaces.flatten writes them in
    assert layout.names == ("arm.grip[0]", "arm.joint[0]", "arm.joint[1]", "mode[0]", "mode[1]",
                            "mode[2]", "pos[0]", "pos[1]", "pos[2]", "pos[3]")
    assert [f.group for f in layout][:3] == ["arm", "arm", "arm"] and layout[3].group == "mode"
    assert dict_layout(spaces.Box(-1, 1, (3,))) is None
    env = FlatObservation(gym.make("DictObsTest/Sign-v0"))
    assert env.feature_layout.names == tuple(FLAT_NAMES)
    obs, _ = env.reset(seed=3)
    inner = env.unwrapped
    assert obs[3] == inner.pos[0] and obs[int(inner.mode)] == 1.0  # mode is one-hot
    # a user's names still win
    named = FlatObservation(gym.make("DictObsTest/Sign-v0"), feature_names=list("abcde"))
    assert named.feature_layout.names == tuple("abcde")


# ---------------------------------------------------------------------------- refusals
@pytest.mark.parametrize("kind", sorted(UNREADABLE))
def test_a_dict_with_a_part_a_tree_cannot_read_is_one_line(kind, tmp_path) -> None:
    with pytest.raises(SpaceMismatchError) as err:
        flat_space(spaces.Dict({"pos": spaces.Box(-1, 1, (2,)), "extra": UNREADABLE[kind]}))
    message = str(err.value)
    assert f"its part ['extra'] is a {kind}" in message and "\n" not in message
    run = tmp_path / "run"
    with pytest.raises(SpaceMismatchError, match=f"is a {kind}") as err:
        Distiller(n_iter=1, n_trajectories=2, run_dir=str(run)).fit(
            lambda obs: np.zeros(len(obs), np.int64), env_id=f"DictObsTest/{kind}-v0"
        )
    assert "\n" not in str(err.value)
    assert not (run / "history.jsonl").exists()  # refused before any rollout


# ---------------------------------------------------------------------------- SB3 experts
@pytest.mark.slow  # trains a small PPO first (the module's fixture)
def test_an_sb3_dict_expert_acts_on_dicts_and_on_flat_vectors(ppo) -> None:
    model, _ = ppo
    expert = as_expert(model)
    assert isinstance(expert, SB3Expert) and isinstance(expert.observation_space, spaces.Dict)
    env = SignEnv()
    obs, _ = env.reset(seed=0)
    single = expert.act(obs)  # one observation is a batch of one
    assert single.shape == (1,) and single[0] == model.predict(obs, deterministic=True)[0]
    flat = adapt_expert(expert, flat_space(SignEnv.observation_space))
    assert isinstance(flat, FlatInputExpert)
    data = collect(flat, GymEnvFactory("DictObsTest/Sign-v0"), None, 3, 20, seed=5)
    # the same actions as SB3's own predict on the unflattened observations
    rows = [spaces.unflatten(SignEnv.observation_space, x) for x in data.obs]
    own = [int(model.predict(r, deterministic=True)[0]) for r in rows]
    assert data.labels.tolist() == own
    np.testing.assert_allclose(
        np.exp(flat.log_probs(data.obs[:4])).sum(axis=1), 1.0, rtol=1e-6
    )


@pytest.mark.slow  # trains a small PPO first (the module's fixture)
def test_a_saved_dict_expert_loads_without_unpickling(ppo) -> None:
    model, path = ppo
    loaded = load_expert(path)  # the safe loader: JSON entries, SB3's class, weights only
    assert type(loaded.policy).__name__ == "MultiInputActorCriticPolicy"
    assert list(loaded.observation_space.spaces) == ["mode", "pos"]
    obs = {"pos": np.random.default_rng(0).uniform(-1, 1, (50, 2)).astype(np.float32),
           "mode": np.arange(50) % 3}
    np.testing.assert_allclose(loaded.log_probs(obs), as_expert(model).log_probs(obs), atol=1e-6)


def test_a_saved_dict_dqn_loads_without_unpickling(tmp_path) -> None:
    from stable_baselines3 import DQN

    model = DQN("MultiInputPolicy", SignEnv(), seed=0, device="cpu",
                policy_kwargs={"net_arch": [8]})
    model.save(tmp_path / "dqn.zip")
    loaded = load_expert(tmp_path / "dqn.zip")
    obs = {"pos": np.zeros((3, 2), np.float32), "mode": np.array([0, 1, 2])}
    np.testing.assert_allclose(loaded.q_values(obs), as_expert(model).q_values(obs), atol=1e-6)


@pytest.mark.slow  # trains a small PPO first (the module's fixture)
def test_an_sb3_dict_expert_is_distilled_on_the_flat_vector(ppo, tmp_path) -> None:
    model, path = ppo

    def fit(expert, run):
        return Distiller(n_iter=2, n_trajectories=6, n_eval_episodes=4, max_leaf_nodes=16,
                         rollout_policy="student", seed=0, run_dir=str(tmp_path / run)).fit(
            expert, env_id="DictObsTest/Sign-v0")

    d = fit(model, "model")
    tree = d.tree_
    assert list(tree.feature_names) == FLAT_NAMES and tree.n_features == 5
    # the tree imitates the expert on held-out states (flat vectors, seeds 1000..)
    flat = adapt_expert(as_expert(model), flat_space(SignEnv.observation_space))
    held = collect(flat, GymEnvFactory("DictObsTest/Sign-v0"), None, 5, 20, seed=1000)
    fidelity = float((tree.predict(held.obs) == held.labels).mean())
    assert fidelity >= 0.9
    # from the saved .zip (loaded safely): the same dataset, hence the same tree
    again = fit(str(path), "zip").tree_
    assert again.to_dict()["nodes"] == tree.to_dict()["nodes"]
