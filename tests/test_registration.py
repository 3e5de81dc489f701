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
