"""The expert adapter: SB3 models and callables as batched experts, VecNormalize, loading."""

from __future__ import annotations

import contextlib
import json
import pickle
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from msviper_gym.experts import (
    CallableExpert,
    ExpertCapabilityError,
    ExpertError,
    ObsNormalizer,
    PickleTrustError,
    SB3Expert,
    SpaceMismatchError,
    as_expert,
    detect_algorithm,
    load_expert,
    load_policy,
)
from msviper_gym.rollouts import GymEnvFactory, collect


def balance(obs: np.ndarray) -> np.ndarray:
    """Hand-written CartPole expert: push towards where the pole falls."""
    return (obs[:, 2] + 0.5 * obs[:, 3] > 0).astype(int)


def cartpole_obs(n: int, seed: int = 0) -> np.ndarray:
    env = gym.make("CartPole-v1")
    rng = np.random.default_rng(seed)
    rows = []
    obs, _ = env.reset(seed=seed)
    for _ in range(n):
        rows.append(obs)
        obs, _, term, trunc, _ = env.step(int(rng.integers(2)))
        if term or trunc:
            obs, _ = env.reset(seed=int(rng.integers(1 << 30)))
    return np.asarray(rows, dtype=np.float32)


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Tiny PPO, A2C and DQN models on CartPole (a few hundred steps) and their zips."""
    from stable_baselines3 import A2C, DQN, PPO

    folder = tmp_path_factory.mktemp("models")
    ppo = PPO(
        "MlpPolicy", "CartPole-v1", n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu"
    )
    ppo.learn(64)
    a2c = A2C("MlpPolicy", "CartPole-v1", n_steps=8, seed=0, device="cpu")
    a2c.learn(32)
    dqn = DQN("MlpPolicy", "CartPole-v1", learning_starts=16, seed=0, device="cpu")
    dqn.learn(64)
    out = {"ppo": ppo, "a2c": a2c, "dqn": dqn}
    for name, model in list(out.items()):
        model.save(folder / f"{name}.zip")
        out[f"{name}_zip"] = folder / f"{name}.zip"
    return out


# ---------------------------------------------------------------------------- callables
def test_callable_expert_is_batched_and_accepts_one_observation() -> None:
    expert = as_expert(balance, observation_space=gym.spaces.Box(-5, 5, (4,)))
    obs = cartpole_obs(20)
    assert isinstance(expert, CallableExpert)
    np.testing.assert_array_equal(expert.act(obs), balance(obs))
    assert expert.act(obs[3]).shape == (1,)
    assert expert.act(obs[3])[0] == balance(obs[3:4])[0]


def test_callable_that_is_not_batched_is_reported() -> None:
    expert = as_expert(lambda obs: 1)
    with pytest.raises(ExpertError, match="returned 1 actions for 5 observations"):
        expert.act(np.zeros((5, 4)))


def test_callable_log_probs_are_normalised_and_q_values_passed_through() -> None:
    logits = np.array([[2.0, 0.0, -1.0], [0.0, 0.0, 0.0]])
    expert = as_expert(
        lambda obs: np.zeros(len(obs), int),
        log_probs=lambda obs: logits,
        q_values=lambda obs: logits * 10,
    )
    lp = expert.log_probs(np.zeros((2, 1)))
    np.testing.assert_allclose(np.exp(lp).sum(axis=1), 1.0)
    np.testing.assert_allclose(lp[0, 0] - lp[0, 1], 2.0)
    np.testing.assert_array_equal(expert.q_values(np.zeros((2, 1))), logits * 10)
    assert expert.has_log_probs and expert.has_q_values


def test_missing_capabilities_raise_typed_errors() -> None:
    expert = as_expert(balance)
    assert not expert.has_log_probs and not expert.has_q_values
    with pytest.raises(ExpertCapabilityError, match="log_probs"):
        expert.log_probs(np.zeros((1, 4)))
    with pytest.raises(NotImplementedError, match="Q-values"):
        expert.q_values(np.zeros((1, 4)))


def test_objects_that_are_not_experts_are_refused() -> None:
    with pytest.raises(ExpertError, match="cannot use a int as an expert"):
        as_expert(3)


# ---------------------------------------------------------------------------- SB3
def test_ppo_expert_matches_the_model(models: dict) -> None:
    model = models["ppo"]
    expert = as_expert(model)
    obs = cartpole_obs(50)
    assert isinstance(expert, SB3Expert) and expert.name == "PPO"
    actions, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(expert.act(obs), actions)
    lp = expert.log_probs(obs)
    assert lp.shape == (50, 2)
    np.testing.assert_allclose(np.exp(lp).sum(axis=1), 1.0, rtol=1e-5)
    import torch

    with torch.no_grad():
        dist = model.policy.get_distribution(torch.as_tensor(obs))
        ref = dist.distribution.logits.numpy()
    np.testing.assert_allclose(lp, ref - np.log(np.exp(ref).sum(1, keepdims=True)), atol=1e-5)
    assert expert.has_log_probs and not expert.has_q_values
    with pytest.raises(ExpertCapabilityError):
        expert.q_values(obs)


def test_dqn_expert_gives_q_values(models: dict) -> None:
    import torch

    model = models["dqn"]
    expert = as_expert(model)
    obs = cartpole_obs(30)
    with torch.no_grad():
        q = model.q_net(torch.as_tensor(obs)).numpy()
    np.testing.assert_allclose(expert.q_values(obs), q, rtol=1e-6)
    np.testing.assert_array_equal(expert.act(obs), model.predict(obs, deterministic=True)[0])
    assert expert.has_q_values and not expert.has_log_probs
    with pytest.raises(ExpertCapabilityError, match="no action probabilities"):
        expert.log_probs(obs)


def test_sb3_policy_object_is_accepted(models: dict) -> None:
    obs = cartpole_obs(10)
    np.testing.assert_array_equal(
        as_expert(models["a2c"].policy).act(obs), as_expert(models["a2c"]).act(obs)
    )


def test_sb3_expert_pickles_and_keeps_its_actions(models: dict) -> None:
    expert = as_expert(models["ppo"])
    clone = pickle.loads(pickle.dumps(expert))
    obs = cartpole_obs(40)
    np.testing.assert_array_equal(clone.act(obs), expert.act(obs))
    assert clone.fingerprint() == expert.fingerprint()


def test_fingerprint_changes_with_the_parameters(models: dict) -> None:
    from stable_baselines3 import PPO

    other = PPO("MlpPolicy", "CartPole-v1", seed=1, device="cpu")
    assert as_expert(other).fingerprint() != as_expert(models["ppo"]).fingerprint()


# ---------------------------------------------------------------------------- loading
@pytest.mark.parametrize("name, algo", [("ppo", "PPO"), ("a2c", "A2C"), ("dqn", "DQN")])
def test_load_expert_detects_the_algorithm(models: dict, name: str, algo: str) -> None:
    path = models[f"{name}_zip"]
    assert detect_algorithm(path) == algo
    expert = load_expert(path)
    assert expert.name == algo
    obs = cartpole_obs(25)
    np.testing.assert_array_equal(expert.act(obs), models[name].predict(obs, deterministic=True)[0])


def test_load_expert_with_an_explicit_algorithm(models: dict) -> None:
    assert load_expert(models["ppo_zip"], algo="ppo").name == "PPO"
    with pytest.raises(ExpertError, match=r"unknown algorithm 'PP0'.*Did you mean 'PPO'"):
        load_expert(models["ppo_zip"], algo="PP0")


def test_load_expert_reports_missing_and_foreign_files(tmp_path) -> None:
    with pytest.raises(ExpertError, match="does not exist"):
        load_expert(tmp_path / "nope.zip")
    bad = tmp_path / "bad.zip"
    bad.write_text("not a zip")
    with pytest.raises(ExpertError, match="is a corrupt zip file"):
        load_expert(bad)
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as z:
        z.writestr("hello.txt", "hi")
    with pytest.raises(ExpertError, match="without a 'data' entry, so not a stable-baselines3"):
        load_expert(other)


# ---------------------------------------------------------------------------- VecNormalize
@pytest.fixture(scope="module")
def normalized(tmp_path_factory: pytest.TempPathFactory) -> dict:
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize(make_vec_env("CartPole-v1", n_envs=2, seed=0), norm_reward=False)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    folder = tmp_path_factory.mktemp("vecnorm")
    venv.save(folder / "vecnormalize.pkl")
    model.save(folder / "ppo.zip")
    assert not np.allclose(venv.obs_rms.mean, 0.0)  # statistics were learned
    return {
        "model": model,
        "venv": venv,
        "stats": folder / "vecnormalize.pkl",
        "zip": folder / "ppo.zip",
    }


def test_vecnormalize_expert_takes_original_observations(normalized: dict) -> None:
    model, venv = normalized["model"], normalized["venv"]
    obs = cartpole_obs(60, seed=3)
    reference = model.predict(venv.normalize_obs(obs), deterministic=True)[0]
    for source in (venv, normalized["stats"], str(normalized["stats"])):
        expert = as_expert(model, vec_normalize=source)
        np.testing.assert_array_equal(expert.act(obs), reference)
    loaded = load_expert(normalized["zip"], vec_normalize=normalized["stats"])
    np.testing.assert_array_equal(loaded.act(obs), reference)
    # Without the statistics the network sees raw values and acts differently somewhere.
    raw = as_expert(model).act(cartpole_obs(400, seed=5))
    normed = as_expert(model, vec_normalize=venv).act(cartpole_obs(400, seed=5))
    assert (raw != normed).any()


def test_dataset_keeps_original_readable_observations(normalized: dict) -> None:
    """Trees split on original values: the rollout dataset holds the env's raw observations."""
    model, venv = normalized["model"], normalized["venv"]
    expert = as_expert(model, vec_normalize=normalized["stats"])
    data = collect(expert, GymEnvFactory("CartPole-v1", vectorization="none"), None, 2, 40, seed=11)
    first, _ = gym.make("CartPole-v1").reset(seed=11)
    np.testing.assert_array_equal(data.obs[0], first)
    np.testing.assert_array_equal(
        data.labels, model.predict(venv.normalize_obs(data.obs), deterministic=True)[0]
    )
    # raw CartPole angles are within +-0.21 rad; normalised values would spread over several units
    assert np.abs(data.obs[:, 2]).max() < 0.25


def test_vecnormalize_stats_file_errors(tmp_path, models: dict) -> None:
    with pytest.raises(ExpertError, match="does not exist"):
        as_expert(models["ppo"], vec_normalize=tmp_path / "missing.pkl")
    junk = tmp_path / "junk.pkl"
    junk.write_bytes(b"\x00junk")
    with pytest.raises(ExpertError, match="cannot read VecNormalize statistics"):
        as_expert(models["ppo"], vec_normalize=junk)
    with pytest.raises(ExpertError, match="expected a VecNormalize"):
        as_expert(models["ppo"], vec_normalize=object())


# ---------------------------------------------------------------------------- spaces
def test_space_mismatch_names_both_spaces(models: dict) -> None:
    expert = as_expert(models["ppo"])
    acrobot = gym.make("Acrobot-v1")
    with pytest.raises(SpaceMismatchError) as info:
        expert.check_spaces(acrobot.observation_space, acrobot.action_space)
    message = str(info.value)
    assert "(4,)" in message and "(6,)" in message and "PPO" in message
    box4 = gym.spaces.Box(-1, 1, (4,))
    with pytest.raises(SpaceMismatchError, match=r"Discrete\(2\).*Discrete\(3\)"):
        expert.check_spaces(box4, gym.spaces.Discrete(3))
    with pytest.raises(SpaceMismatchError, match="needs a Discrete action space"):
        expert.check_spaces(box4, gym.spaces.Box(-1, 1, (2,)))
    expert.check_spaces(box4, gym.spaces.Discrete(2))  # matching spaces pass


def test_distiller_refuses_a_mismatched_expert(models: dict, tmp_path) -> None:
    from msviper_gym.distill import make_distiller

    distiller = make_distiller("bc", n_trajectories=1, run_dir=str(tmp_path / "run"))
    with pytest.raises(SpaceMismatchError, match=r"\(6,\)"):
        distiller.fit(models["ppo"], env_id="Acrobot-v1")
    assert not (tmp_path / "run" / "config.json").exists()


# ---------------------------------------------------------------------------- trust boundary
class _Payload:
    """Unpickling this writes a marker file: the stand-in for a hostile file's code."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path(self.marker).write_text, ("pwned",))


def _with_payload(source: Path, target: Path, marker: Path, key: str = "policy_class") -> Path:
    """Copy an SB3 zip, replacing the pickled bytes of ``data[key]`` by the payload."""
    import base64

    import cloudpickle

    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for item in zin.infolist():
            raw = zin.read(item.filename)
            if item.filename == "data":
                data = json.loads(raw)
                blob = base64.b64encode(cloudpickle.dumps(_Payload(str(marker)))).decode()
                entry = data[key] if isinstance(data.get(key), dict) else {}
                data[key] = {**entry, ":serialized:": blob}
                raw = json.dumps(data).encode()
            zout.writestr(item, raw)
    return target


@pytest.mark.parametrize("key", ["policy_class", "observation_space", "lr_schedule"])
def test_a_payload_in_an_expert_zip_does_not_run_by_default(
    models: dict, tmp_path: Path, key: str
) -> None:
    marker = tmp_path / "marker"
    hostile = _with_payload(models["ppo_zip"], tmp_path / "hostile.zip", marker, key)
    expert = load_expert(hostile)  # every pickled entry is skipped: the file still loads
    assert not marker.exists()
    obs = cartpole_obs(30)
    np.testing.assert_array_equal(expert.act(obs), as_expert(models["ppo"]).act(obs))
    load_policy(hostile)
    as_expert(hostile)
    assert not marker.exists()
    # Opting in is what runs it (SB3's own load unpickles every entry; the payload's result is
    # no policy class, so loading may then fail).
    with contextlib.suppress(ExpertError):
        load_expert(hostile, trust=True)
    assert marker.read_text() == "pwned"


def test_a_custom_policy_class_needs_trust_and_the_error_names_it(tmp_path: Path) -> None:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.policies import ActorCriticPolicy

    class MyPolicy(ActorCriticPolicy):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)

    model = PPO(MyPolicy, "CartPole-v1", n_steps=16, batch_size=16, seed=0, device="cpu")
    model.save(tmp_path / "custom.zip")
    with pytest.raises(PickleTrustError, match=r"policy class .*MyPolicy.*--trust-pickle"):
        load_expert(tmp_path / "custom.zip")
    # Known torch classes in policy_kwargs are rebuilt from their names; others are refused.
    relu = PPO(
        "MlpPolicy", "CartPole-v1", n_steps=16, batch_size=16, seed=0, device="cpu",
        policy_kwargs={"activation_fn": torch.nn.ReLU, "net_arch": [8]},
    )
    relu.save(tmp_path / "relu.zip")
    obs = cartpole_obs(40)
    safe = load_expert(tmp_path / "relu.zip")
    np.testing.assert_array_equal(safe.act(obs), as_expert(relu).act(obs))
    assert safe.fingerprint() == as_expert(relu).fingerprint()

    class MyActivation(torch.nn.ReLU):
        pass

    custom = PPO(
        "MlpPolicy", "CartPole-v1", n_steps=16, batch_size=16, seed=0, device="cpu",
        policy_kwargs={"activation_fn": MyActivation},
    )
    custom.save(tmp_path / "custom_act.zip")
    with pytest.raises(PickleTrustError, match=r"policy_kwargs\['activation_fn'\].*trust=True"):
        load_expert(tmp_path / "custom_act.zip")
    assert load_expert(tmp_path / "custom_act.zip", trust=True).algo == "PPO"


def test_safe_loading_gives_the_same_expert_as_sb3s_load(models: dict) -> None:
    obs = cartpole_obs(80, seed=2)
    for name in ("ppo", "a2c", "dqn"):
        safe = load_expert(models[f"{name}_zip"])
        trusted = load_expert(models[f"{name}_zip"], trust=True)
        assert safe.fingerprint() == trusted.fingerprint()
        np.testing.assert_array_equal(safe.act(obs), trusted.act(obs))


def test_the_shipped_expert_loads_without_unpickling(monkeypatch: pytest.MonkeyPatch) -> None:
    import cloudpickle

    from msviper_gym.resources import expert_path

    def refuse(*args, **kwargs):
        raise AssertionError("unpickled")

    monkeypatch.setattr(cloudpickle, "loads", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    expert = load_expert(expert_path("indoor"))
    assert expert.algo == "PPO" and expert.observation_space.shape == (213,)


def test_a_payload_in_vecnormalize_statistics_does_not_run(
    normalized: dict, models: dict, tmp_path: Path
) -> None:
    marker = tmp_path / "marker"
    hostile = tmp_path / "vecnormalize.pkl"
    hostile.write_bytes(pickle.dumps(_Payload(str(marker))))
    with pytest.raises(PickleTrustError, match=r"refusing to unpickle.*--trust-pickle"):
        as_expert(models["ppo"], vec_normalize=hostile)
    with pytest.raises(PickleTrustError):
        load_expert(normalized["zip"], vec_normalize=hostile)
    assert not marker.exists()
    with pytest.raises(ExpertError):  # trusted: the code runs, then it is no VecNormalize
        as_expert(models["ppo"], vec_normalize=hostile, trust=True)
    assert marker.exists()
    # real statistics read safely equal what pickle gives
    safe = ObsNormalizer.from_vec_normalize(normalized["stats"])
    trusted = ObsNormalizer.from_vec_normalize(normalized["stats"], trust=True)
    assert safe.fingerprint() == trusted.fingerprint()


def test_cli_commands_refuse_a_payload_and_name_the_flag(
    models: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from msviper_gym.cli import main

    marker = tmp_path / "marker"
    stats = tmp_path / "vn.pkl"
    stats.write_bytes(pickle.dumps(_Payload(str(marker))))
    out = tmp_path / "run"
    args = ["distill", "--env", "CartPole-v1", "--expert", str(models["ppo_zip"]), "--out",
            str(out), "--vecnormalize", str(stats), "--quiet"]
    assert main(args) == 1
    assert "--trust-pickle" in capsys.readouterr().err
    assert main(["evaluate", str(models["ppo_zip"]), "--env", "CartPole-v1", "--episodes", "1",
                 "--vecnormalize", str(stats)]) == 1
    err = capsys.readouterr().err
    assert "--trust-pickle" in err and len(err.splitlines()) == 1
    assert not marker.exists()
    hostile = _with_payload(models["ppo_zip"], tmp_path / "hostile.zip", marker)
    assert main(["evaluate", str(hostile), "--env", "CartPole-v1", "--episodes", "1"]) == 0
    assert not marker.exists()


def test_evaluate_of_a_corrupt_zip_says_corrupt_zip(
    models: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from msviper_gym.cli import main

    broken = tmp_path / "broken.zip"
    broken.write_bytes(models["ppo_zip"].read_bytes()[:5000])
    assert main(["evaluate", str(broken), "--env", "CartPole-v1", "--episodes", "1"]) == 1
    err = capsys.readouterr().err
    assert "corrupt zip" in err and "UTF-8" not in err
    renamed = tmp_path / "policy.bin"
    renamed.write_bytes(models["ppo_zip"].read_bytes()[:5000])
    with pytest.raises(ExpertError, match="corrupt zip"):
        load_policy(renamed)
