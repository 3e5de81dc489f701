"""Registration of the envs listed in a registry file."""

from __future__ import annotations

import textwrap
from pathlib import Path

import gymnasium as gym
import pytest

import msviper_gym
from msviper_gym.registration import RegistryError, load_registry, register_envs

TOY_ENTRY = "tests.toy_envs:ToyEnv"


def _write(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "registry.toml"
    path.write_text(textwrap.dedent(body), encoding="utf-8")
    return path


@pytest.fixture
def toy_registry(tmp_path: Path):
    path = _write(
        tmp_path,
        f"""
        [[env]]
        id = "MSViperTest/Toy-v0"
        entry_point = "{TOY_ENTRY}"
        max_episode_steps = 7
        default_scenario = "easy"
        kwargs = {{ size = 3 }}
        notes = "v0: a test env"
        """,
    )
    yield path
    gym.registry.pop("MSViperTest/Toy-v0", None)


def test_register_makes_env_with_registry_settings(toy_registry: Path) -> None:
    ids = register_envs(toy_registry)
    assert ids == ["MSViperTest/Toy-v0"]
    env = gym.make("MSViperTest/Toy-v0")
    assert env.spec.max_episode_steps == 7
    assert env.unwrapped.scenario == "easy"
    assert env.unwrapped.size == 3
    env.reset(seed=0)
    steps = 0
    truncated = terminated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, _ = env.step(0)
        steps += 1
    assert steps == 7 and truncated


def test_register_is_idempotent(toy_registry: Path) -> None:
    register_envs(toy_registry)
    spec = gym.spec("MSViperTest/Toy-v0")
    assert register_envs(toy_registry) == ["MSViperTest/Toy-v0"]
    assert gym.spec("MSViperTest/Toy-v0") is spec


def test_conflicting_registration_is_refused(toy_registry: Path, tmp_path: Path) -> None:
    register_envs(toy_registry)
    other = tmp_path / "other"
    other.mkdir()
    clash = _write(other, 'env = [{ id = "MSViperTest/Toy-v0", entry_point = "x.y:Z" }]\n')
    with pytest.raises(RegistryError, match="already registered"):
        register_envs(clash)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("[[env]]\nentry_point = 'a:b'\n", "missing required key"),
        ("[[env]]\nid = 'A/B-v0'\nentry_point = 'a:b'\nentrypoint = 'x'\n", "unknown key"),
        ("[[env]]\nid = 'A/B-v0'\nentry_point = 'no_colon'\n", "module:Name"),
        ("[[env]]\nid = 'A/B-v0'\nentry_point = 'a:b'\n[[env]]\nid = 'A/B-v0'\nentry_point = 'a:b'\n", "twice"),
        ("env = 3\n", "array of tables"),
        ("[[env]\n", "not valid TOML"),
        ("[things]\n", "unknown top-level"),
    ],
)
def test_malformed_registry_is_rejected(tmp_path: Path, body: str, message: str) -> None:
    with pytest.raises(RegistryError, match=message):
        load_registry(_write(tmp_path, body))


def test_package_registry_loads_and_is_registered() -> None:
    records = load_registry()
    for record in records:
        assert record.id in gym.registry
    # importing again registers nothing new and raises nothing
    assert msviper_gym.register_envs() == [r.id for r in records]


# --------------------------------------------------------------------------- one source of config
def test_the_registry_scenario_file_is_what_the_env_reads() -> None:
    from msviper_gym.registration import env_record, scenario_set

    record = env_record("MSViper/Indoor-v0")
    assert record.scenario_file == "indoor.toml"
    assert gym.spec("MSViper/Indoor-v0").kwargs["scenario_file"] == record.scenario_file
    env = gym.make("MSViper/Indoor-v0")
    try:
        assert Path(env.unwrapped.scenarios.source).name == "indoor.toml"
        assert env.unwrapped.scenarios is scenario_set("MSViper/Indoor-v0")  # one parsed copy
    finally:
        env.close()


@pytest.fixture
def indoor_copy(tmp_path: Path):
    """A user registry whose env is the Indoor env on a scenario file of its own."""
    from msviper_gym.resources import scenario_path

    text = scenario_path("indoor").read_text(encoding="utf-8")
    old = 'order = ["empty", "static", "pedestrians", "crowd"]'
    assert old in text
    scenarios = tmp_path / "indoor-short.toml"
    scenarios.write_text(
        text.replace(old, 'order = ["static", "crowd"]').replace(
            "timesteps = [300000, 600000, 900000, 1200000]", "timesteps = [11, 22]"
        ),
        encoding="utf-8",
    )
    registry = _write(
        tmp_path,
        f"""
        [[env]]
        id = "MSViperTest/IndoorShort-v0"
        entry_point = "msviper_gym.envs.indoor:make_indoor_env"
        vector_entry_point = "msviper_gym.envs.indoor:make_indoor_vector_env"
        scenario_file = "{scenarios.as_posix()}"
        default_scenario = "static"
        """,
    )
    register_envs(registry)
    yield "MSViperTest/IndoorShort-v0"
    gym.registry.pop("MSViperTest/IndoorShort-v0", None)


def test_everyone_reads_the_curriculum_of_the_registry_file(indoor_copy: str) -> None:
    from msviper_gym.registration import scenario_set
    from msviper_gym.rollouts import GymEnvFactory
    from msviper_gym.training import curriculum_stages, default_budgets

    assert scenario_set(indoor_copy).curriculum == ("static", "crowd")
    env = gym.make(indoor_copy)
    try:
        assert env.unwrapped.scenarios.curriculum == ("static", "crowd")
    finally:
        env.close()
    assert GymEnvFactory(indoor_copy).scenario_names() == ["static", "crowd"]
    assert default_budgets(indoor_copy) == [11, 22]
    assert [s.scenario for s in curriculum_stages(indoor_copy, 5)] == ["static", "crowd"]


def test_an_id_outside_the_registry_has_no_scenario_set() -> None:
    from msviper_gym.registration import env_record, scenario_set

    assert scenario_set("CartPole-v1") is None
    with pytest.raises(RegistryError, match=r"unknown env id 'MSViper/Indor-v0'.*Did you mean 'MSViper/Indoor-v0'"):
        env_record("MSViper/Indor-v0")


def test_a_registry_key_typo_names_the_nearest_key(tmp_path: Path) -> None:
    body = "[[env]]\nid = 'A/B-v0'\nentry_point = 'a:b'\nscenario_fil = 'x.toml'\n"
    with pytest.raises(RegistryError, match=r"unknown key 'scenario_fil'.*Did you mean 'scenario_file'"):
        load_registry(_write(tmp_path, body))


def test_the_registry_time_limit_is_the_scenario_files_longest() -> None:
    """``max_episode_steps`` in registry.toml is a backstop equal to the longest scenario limit;
    the scenario file stays the source, this keeps the two from drifting apart."""
    from msviper_gym.registration import env_record, scenario_set

    record = env_record("MSViper/Indoor-v0")
    assert record.max_episode_steps == scenario_set(record.id).max_episode_steps()
