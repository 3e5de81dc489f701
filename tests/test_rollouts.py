"""The rollout engine: datasets, DAgger labels, beta-mixtures, backends and determinism."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from msviper_gym.actions import STANDARD_ACTIONS
from msviper_gym.rollouts import (
    BackendError,
    BetaMixture,
    EnvFactoryError,
    GymEnvFactory,
    RolloutEngine,
    RolloutError,
    Rollouts,
    UnknownScenarioError,
    collect,
)
from msviper_gym.tree import DecisionTree

FIELDS = ("obs", "labels", "actions", "episode", "step", "reward", "terminated", "truncated")


def balance(obs: np.ndarray) -> np.ndarray:
    """Hand-written CartPole expert."""
    return (obs[:, 2] + 0.5 * obs[:, 3] > 0).astype(int)


def make_cartpole(scenario: str | None, seed: int) -> gym.Env:
    """Scenarios as env kwargs variants: different time limits."""
    steps = {"short": 30, "long": 120, None: 200}[scenario]
    return gym.make("CartPole-v1", max_episode_steps=steps)


class Corridor(gym.Env):
    """Robot on a line with the standard action table: forward actions move it 0.5 towards the
    goal at 10 (success), stop moves it back 1 towards the wall at 0 (collision), turning on the
    spot does not move it (a timeout: freezing)."""

    observation_space = gym.spaces.Box(-5.0, 15.0, (3,), np.float32)
    action_space = gym.spaces.Discrete(6)
    action_table = STANDARD_ACTIONS
    dt = 0.1

    def __init__(self, limit: int = 25) -> None:
        self.limit = limit

    def _obs(self) -> np.ndarray:
        return np.array([self.x, self.t / self.limit, float(self.x > 8)], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = 3.0 + self.np_random.uniform(0, 1), 0
        return self._obs(), {}

    def step(self, action):
        lin, ang = STANDARD_ACTIONS.fractions[int(action)]
        self.x += 0.5 * lin if lin else (-1.0 if ang == 0 else 0.0)
        self.t += 1
        success, collision = self.x >= 10, self.x <= 0
        truncated = self.t >= self.limit and not (success or collision)
        info = {
            "is_success": success,
            "collision": collision,
            "timeout": truncated,
            "executed_velocity": np.array([0.5 * lin, 1.5 * ang]),
        }
        reward = 20.0 if success else (-20.0 if collision else 0.1 * lin)
        return self._obs(), reward, success or collision, truncated, info


def make_corridor(scenario: str | None, seed: int) -> gym.Env:
    return Corridor(limit={"tight": 12}.get(scenario, 25))


def constant_tree(action: int, n_features: int) -> DecisionTree:
    return DecisionTree(
        feature=[-1], threshold=[0.0], left=[-1], right=[-1], action=[action], n_features=n_features
    )


def assert_same(a: Rollouts, b: Rollouts) -> None:
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for key in a.episodes:
        np.testing.assert_array_equal(a.episodes[key], b.episodes[key], err_msg=key)


# ---------------------------------------------------------------------------- the dataset
def test_collect_returns_labelled_episodes() -> None:
    data = collect(balance, make_cartpole, "short", 4, 50, seed=7)
    n = len(data)
    assert data.obs.shape == (n, 4) and data.labels.shape == (n,)
    np.testing.assert_array_equal(data.labels, balance(data.obs))
    np.testing.assert_array_equal(data.actions, data.labels)  # the expert acted
    assert data.n_episodes == 4 and data.episodes["seed"].tolist() == [7, 8, 9, 10]
    assert data.episodes["length"].sum() == n
    assert set(np.unique(data.episode)) == {0, 1, 2, 3}
    starts = np.flatnonzero(data.step == 0)
    assert starts.tolist() == np.cumsum([0, *data.episodes["length"][:-1]]).tolist()
    assert data.truncated.sum() == 4 and not data.terminated.any()  # balanced to the 30-step limit
    s = data.summary()
    assert s["n_samples"] == n and s["timeout_rate"] == 1.0 and s["success_rate"] is None
    # the episode's first observation is what the env returns for its seed
    first, _ = make_cartpole("short", 0).reset(seed=7)
    np.testing.assert_array_equal(data.obs[0], first)


def test_max_steps_cuts_episodes() -> None:
    data = collect(balance, make_cartpole, "long", 3, 17, seed=0)
    assert data.episodes["length"].tolist() == [17, 17, 17]
    assert not data.truncated.any() and not data.terminated.any()
    assert data.episodes["timeout"].all()  # cut without success or collision


def test_info_flags_are_summarised_per_episode() -> None:
    def go(obs):
        return np.full(len(obs), 2)

    def back(obs):
        return np.full(len(obs), 3)

    def spin(obs):
        return np.full(len(obs), 1)

    for policy, flag in ((go, "success"), (back, "collision"), (spin, "timeout")):
        data = collect(policy, make_corridor, None, 3, 100, seed=1)
        s = data.summary()
        assert s[f"{flag}_rate"] == 1.0, (flag, s)
        others = {"success", "collision", "timeout"} - {flag}
        assert all(s[f"{o}_rate"] == 0.0 for o in others), s


def test_student_acts_but_the_expert_labels() -> None:
    tree = constant_tree(0, 4)
    data = collect(tree, make_cartpole, "short", 3, 30, seed=2, expert=balance)
    assert (data.actions == 0).all()
    np.testing.assert_array_equal(data.labels, balance(data.obs))
    assert (data.labels == 1).any()  # the expert disagrees somewhere: DAgger labels differ


def test_student_without_expert_is_an_error() -> None:
    with pytest.raises(RolloutError, match="pass expert="):
        collect(constant_tree(0, 4), make_cartpole, "short", 1, 10)


def test_weighting_fills_the_gap() -> None:
    def q(obs):
        return np.stack([obs[:, 2], -obs[:, 2]], axis=1)

    from msviper_gym.experts import as_expert

    expert = as_expert(balance, q_values=q)
    data = collect(expert, make_cartpole, "short", 2, 20, seed=0, weighting="q_gap")
    np.testing.assert_allclose(data.gap, 2 * np.abs(data.obs[:, 2]), rtol=1e-6)
    assert collect(expert, make_cartpole, "short", 2, 20, seed=0).gap is None


# ---------------------------------------------------------------------------- determinism
def test_same_seed_same_dataset_other_seed_other_dataset() -> None:
    a = collect(balance, make_cartpole, "long", 3, 60, seed=5)
    assert_same(a, collect(balance, make_cartpole, "long", 3, 60, seed=5))
    b = collect(balance, make_cartpole, "long", 3, 60, seed=6)
    assert not np.array_equal(a.obs[:10], b.obs[:10])


def test_inprocess_and_process_backends_give_identical_datasets() -> None:
    a = collect(balance, make_cartpole, "long", 5, 80, seed=3, backend="inprocess")
    b = collect(balance, make_cartpole, "long", 5, 80, seed=3, backend="process", n_workers=2)
    assert_same(a, b)


def test_sync_vector_env_matches_sequential_and_process() -> None:
    factory = GymEnvFactory(
        "CartPole-v1", scenarios={"s": {"max_episode_steps": 40}}, vectorization="sync"
    )
    sequential = GymEnvFactory(
        "CartPole-v1", scenarios={"s": {"max_episode_steps": 40}}, vectorization="none"
    )
    a = collect(balance, factory, "s", 5, 60, seed=9)
    assert_same(a, collect(balance, sequential, "s", 5, 60, seed=9))
    with RolloutEngine("process", 2) as engine:
        assert_same(a, collect(balance, factory, "s", 5, 60, seed=9, engine=engine))
        # the pool is reused across calls
        assert_same(a, collect(balance, factory, "s", 5, 60, seed=9, engine=engine))


def test_sb3_expert_in_worker_processes_matches_inprocess() -> None:
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", "CartPole-v1", seed=0, device="cpu")
    a = collect(model, make_cartpole, "long", 4, 50, seed=1, weighting="logprob_gap")
    b = collect(
        model,
        make_cartpole,
        "long",
        4,
        50,
        seed=1,
        weighting="logprob_gap",
        backend="process",
        n_workers=2,
    )
    assert_same(a, b)
    np.testing.assert_array_equal(a.gap, b.gap)


def test_native_vector_entry_point_is_used_and_deterministic() -> None:
    factory = GymEnvFactory("CartPole-v1", scenarios={"s": {"max_episode_steps": 40}})
    assert factory.has_native_vector()
    venv = factory.make_vec("s", 3, 0)
    assert type(venv.unwrapped).__name__ == "CartPoleVectorEnv"
    venv.close()
    a = collect(balance, factory, "s", 5, 60, seed=4)
    assert a.n_episodes == 5 and a.episodes["length"].max() <= 40
    np.testing.assert_array_equal(a.labels, balance(a.obs))
    assert_same(a, collect(balance, factory, "s", 5, 60, seed=4))


# ---------------------------------------------------------------------------- beta-mixture
def test_beta_mixture_extremes_and_reproducibility() -> None:
    tree = constant_tree(0, 4)
    expert_only = collect(
        BetaMixture(as_expert_(), tree, 1.0), make_cartpole, "long", 3, 50, seed=0
    )
    assert_same(expert_only, collect(balance, make_cartpole, "long", 3, 50, seed=0))
    student_only = collect(
        BetaMixture(as_expert_(), tree, 0.0), make_cartpole, "long", 3, 50, seed=0
    )
    assert (student_only.actions == 0).all()
    np.testing.assert_array_equal(student_only.labels, balance(student_only.obs))
    mixed = collect(BetaMixture(as_expert_(), tree, 0.5), make_cartpole, "long", 3, 50, seed=0)
    agree = mixed.actions == mixed.labels
    assert agree.any() and (~agree).any()
    assert_same(
        mixed, collect(BetaMixture(as_expert_(), tree, 0.5), make_cartpole, "long", 3, 50, seed=0)
    )
    in_workers = collect(
        BetaMixture(as_expert_(), tree, 0.5),
        make_cartpole,
        "long",
        3,
        50,
        seed=0,
        backend="process",
        n_workers=2,
    )
    assert_same(mixed, in_workers)
    with pytest.raises(ValueError, match="probability"):
        BetaMixture(as_expert_(), tree, 1.5)


def as_expert_():
    from msviper_gym.experts import as_expert

    return as_expert(balance)


# ---------------------------------------------------------------------------- errors
def test_unknown_backend_and_scenario_are_named() -> None:
    with pytest.raises(BackendError, match=r"unknown backend 'proces'.*Did you mean 'process'"):
        collect(balance, make_cartpole, "short", 1, 10, backend="proces")
    factory = GymEnvFactory("CartPole-v1", scenarios={"short": {}, "long": {}})
    with pytest.raises(
        UnknownScenarioError, match=r"unknown scenario 'shrt'.*Did you mean 'short'"
    ):
        factory("shrt", 0)
    with pytest.raises(EnvFactoryError, match="does not take a scenario"):
        GymEnvFactory("CartPole-v1")("short", 0)
    with pytest.raises(EnvFactoryError, match="not registered"):
        _ = GymEnvFactory("CartPol-v1").spec
    with pytest.raises(ValueError, match="n_trajectories"):
        collect(balance, make_cartpole, "short", 0, 10)


def test_factory_curriculum_and_horizon() -> None:
    factory = GymEnvFactory("CartPole-v1", scenarios={"a": {"max_episode_steps": 9}, "b": {}})
    assert factory.scenario_names() == ["a", "b"]
    assert factory.horizon("a") == 9 and factory.horizon("b") == 500
    assert GymEnvFactory("CartPole-v1").scenario_names() is None


# ---------------------------------------------------------------------------- ray
@pytest.mark.slow
def test_ray_backend_matches_inprocess() -> None:
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        factory = GymEnvFactory(
            "CartPole-v1", scenarios={"s": {"max_episode_steps": 40}}, vectorization="none"
        )
        a = collect(balance, factory, "s", 3, 50, seed=2)
        b = collect(balance, factory, "s", 3, 50, seed=2, backend="ray", n_workers=1)
        assert_same(a, b)
    finally:
        ray.shutdown()


# ---------------------------------------------------------------------------- the Indoor env
def steer(obs: np.ndarray) -> np.ndarray:
    """Hand-written Indoor expert on the 213 features: spin left when a near cell ahead is
    occupied, else head for the goal."""
    near = obs[:, :70].reshape(-1, 7, 10)[:, :4, 3:7].sum(axis=(1, 2))
    angle = obs[:, 211]
    return np.where(near > 0, 5, np.where(angle > 0.3, 4, np.where(angle < -0.3, 0, 2)))


def test_indoor_native_vector_env_matches_the_process_backend() -> None:
    import msviper_gym  # noqa: F401  (registers the envs)

    if "MSViper/Indoor-v0" not in gym.registry:
        pytest.skip("MSViper/Indoor-v0 is not registered")
    factory = GymEnvFactory("MSViper/Indoor-v0")
    assert factory.has_native_vector()
    a = collect(steer, factory, "static", 4, 120, seed=2)
    b = collect(steer, factory, "static", 4, 120, seed=2, backend="process", n_workers=2)
    assert_same(a, b)
    s = a.summary()
    assert s["success_rate"] is not None and s["collision_rate"] is not None
    assert a.obs.shape[1] == 213


def test_step_recordings_are_the_same_sequential_and_batched() -> None:
    """Executed velocities and info entries are kept per step on either runner; snapshots need
    each env alone, so the engine steps one env at a time when asked for them."""
    from msviper_gym.rollouts import StepRecording, StudentActor, run_vectorized

    actor = StudentActor(DecisionTree(feature=[-1], threshold=[0.0], left=[-1], right=[-1],
                                      action=[1], n_features=4))
    factory = GymEnvFactory("CartPole-v1", vectorization="sync")
    extra = StepRecording(info_keys=("missing",))
    with RolloutEngine("inprocess") as engine:
        batched = engine.run(actor, factory, None, [3, 4], 50, env_seed=3, extra=extra)
        snap = StepRecording(snapshot=_cart_position)
        one_by_one = engine.run(actor, factory, None, [3, 4], 50, env_seed=3, extra=snap)
    for a, b in zip(batched, one_by_one, strict=True):
        np.testing.assert_array_equal(a.actions, b.actions)
        assert a.extra["info"]["missing"] == [None] * a.length
        assert len(b.extra["snapshots"]) == b.length + 1
        assert b.extra["snapshots"][0] == pytest.approx(b.obs[0][0])
    with pytest.raises(ValueError, match="snapshots need one env"):
        run_vectorized(actor, factory.make_vec(None, 2, 0), [0, 1], [0, 1], 5, extra=snap)


def _cart_position(env: gym.Env) -> float:
    return float(env.unwrapped.state[0])
