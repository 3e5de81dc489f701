"""The curriculum E of a run: the stages given, or the env's own order."""

from __future__ import annotations

from collections.abc import Sequence

from msviper_gym.experiments.spec import RunSpecError

__all__ = ["resolve_curriculum"]


def resolve_curriculum(
    env_id: str, curriculum: Sequence[str] | None = None, *, error: type[RunSpecError] = RunSpecError
) -> list[str]:
    """The stages E: ``curriculum`` when given, else the env's own curriculum order; raises
    ``error`` when the env declares none."""
    from msviper_gym.rollouts import as_env_factory

    if curriculum is not None:
        return list(curriculum)
    names = as_env_factory(env_id).scenario_names()
    if not names:
        raise error(f"{env_id} declares no curriculum; give the stages (--curriculum A,B,..)")
    return list(names)
