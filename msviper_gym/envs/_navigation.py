"""What the two lidar-navigation families share (``MSViper/Indoor-v0``, ``MSViper/FindFollow-v0``).

Both drive the same robot with the same ``Dict`` observation (``goal``, ``prev_action``,
``scan``) through a batched simulation of one world, render with the same window, and offer the
paper's 213-feature observation through the same factories:

* :data:`RENDER_MODES`, :data:`OBSERVATION_MODES` and :class:`UnknownObservationModeError`;
* :func:`check_render_mode` and :func:`check_observation_mode`;
* :func:`with_observation` and :func:`with_vector_observation` - the ``observation=`` choice of
  the registered factories (``"features"`` wraps the env, ``"raw"`` keeps the ``Dict``);
* :class:`NavigationEnv` - the single env's plumbing over its simulation: ``dt``,
  ``scenario``, ``world``, the observation, ``step``, ``render`` and ``close``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar, SupportsFloat

import gymnasium as gym
import numpy as np

from msviper_gym.envs._actions import check_action
from msviper_gym.errors import MsviperError, unknown_name_message

if TYPE_CHECKING:  # pragma: no cover
    from msviper_gym.envs.indoor.world import WorldLayout

__all__ = [
    "OBSERVATION_MODES",
    "RENDER_MODES",
    "NavigationEnv",
    "UnknownObservationModeError",
    "check_observation_mode",
    "check_render_mode",
    "with_observation",
    "with_vector_observation",
]

RENDER_MODES = ["human", "rgb_array"]
OBSERVATION_MODES = ("features", "raw")


class UnknownObservationModeError(MsviperError, ValueError):
    """An ``observation=`` value other than ``"features"`` or ``"raw"``."""


def check_render_mode(render_mode: str | None) -> None:
    """Refuse a ``render_mode`` other than None or one of :data:`RENDER_MODES`."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(unknown_name_message("render_mode", render_mode, [None, *RENDER_MODES]))


def check_observation_mode(observation: str) -> None:
    """Refuse an ``observation=`` value outside :data:`OBSERVATION_MODES` (naming the nearest)."""
    if observation not in OBSERVATION_MODES:
        raise UnknownObservationModeError(
            unknown_name_message("observation mode", observation, OBSERVATION_MODES)
        )


def with_observation(env: gym.Env, observation: str, feature_kwargs: dict[str, Any] | None) -> gym.Env:
    """``env`` as the ``observation`` mode asks: ``"features"`` wraps it in
    :class:`~msviper_gym.wrappers.NavigationFeatureObservation` (with ``feature_kwargs``),
    ``"raw"`` returns it as is."""
    if observation == "features":
        from msviper_gym.wrappers import NavigationFeatureObservation

        env = NavigationFeatureObservation(env, **(feature_kwargs or {}))
    return env


def with_vector_observation(
    env: gym.vector.VectorEnv, observation: str, feature_kwargs: dict[str, Any] | None
) -> gym.vector.VectorEnv:
    """The vector twin of :func:`with_observation`
    (:class:`~msviper_gym.wrappers.NavigationFeatureVectorObservation`)."""
    if observation == "features":
        from msviper_gym.wrappers import NavigationFeatureVectorObservation

        env = NavigationFeatureVectorObservation(env, **(feature_kwargs or {}))
    return env


class NavigationEnv(gym.Env[dict[str, Any], np.int64]):
    """The plumbing of a single lidar-navigation env over its one-world simulation ``sim``.

    The subclass builds ``sim``, ``robot``, ``action_table``, ``render_mode``,
    ``_render_options``, ``_viewer`` (None), ``_action`` (one int64) and ``_started`` (False)
    in its constructor, starts episodes in ``reset`` (setting ``_started``) and gives
    :meth:`_advance` (one simulation step of ``_action``) and :meth:`_render_frame`.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": RENDER_MODES, "render_fps": 10}
    sim: Any
    robot: Any
    _render_options: dict[str, Any]
    _viewer: Any
    _action: np.ndarray
    _started: bool

    @property
    def dt(self) -> float:
        """Simulated seconds per step (the robot's control period)."""
        return float(self.robot.dt)

    @property
    def scenario(self) -> str:
        """The scenario of the current (or next) episode."""
        return self.sim.scenario_names[0]

    @property
    def world(self) -> WorldLayout:
        """A snapshot of the current world (robot, goal, obstacles, people)."""
        return self.sim.world.layout(0)

    def _obs(self) -> dict[str, Any]:
        sim = self.sim
        return {
            "goal": sim.goal_obs[0].copy(),
            "prev_action": np.int64(sim.prev_action[0]),
            "scan": sim.scan[0].copy(),
        }

    def _advance(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step the simulation with ``_action``: (reward, terminated, truncated) arrays."""
        raise NotImplementedError

    def _render_frame(self) -> np.ndarray:
        """The RGB frame of the current world."""
        raise NotImplementedError

    def step(self, action: Any) -> tuple[dict[str, Any], SupportsFloat, bool, bool, dict[str, Any]]:
        """Execute one motion primitive for ``dt`` (0.1 s)."""
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        self._action[0] = check_action(action, self.action_table.n, self.action_table.name)
        reward, terminated, truncated = self._advance()
        if self.render_mode == "human":
            self.render()
        return self._obs(), float(reward[0]), bool(terminated[0]), bool(truncated[0]), self.sim.info(0)

    def render(self) -> np.ndarray | None:
        """An RGB frame (``"rgb_array"``) or a window update (``"human"``)."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or 'human' "
                f"to {type(self).__name__} (or gym.make)."
            )
            return None
        from msviper_gym.envs.indoor.render import show_frame

        frame = self._render_frame()
        if self.render_mode == "rgb_array":
            return frame
        self._viewer = show_frame(self._viewer, frame, self.metadata["render_fps"])
        return None

    def close(self) -> None:
        """Close the pygame window, if any."""
        if self._viewer is not None:
            from msviper_gym.envs.indoor.render import close_viewer

            close_viewer(self._viewer)
            self._viewer = None
