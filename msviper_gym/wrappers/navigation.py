"""The paper's 213-feature navigation observation, for one env and for a vector env."""

from __future__ import annotations

from typing import Any, Literal, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper

from msviper_gym.sensors import LidarSpec
from msviper_gym.wrappers._spaces import (
    ObservationSpaceError,
    box_entry,
    dict_key,
    resolve_lidar_spec,
)
from msviper_gym.wrappers.goal import check_goal_format, check_max_distance, goal_distance_bound
from msviper_gym.wrappers.grid import GridSpec
from msviper_gym.wrappers.prev_action import prev_action_plan
from msviper_gym.wrappers.stack import FeatureStack

__all__ = ["NavigationFeatureObservation", "NavigationFeatureVectorObservation"]


class _Plan:
    """What both navigation wrappers work out from a raw ``Dict`` observation space."""

    def __init__(
        self,
        env: Any,
        observation_space: spaces.Space[Any],
        action_space: spaces.Space[Any],
        num_envs: int,
        where: str,
        *,
        grid_spec: GridSpec | None,
        history: int,
        lidar_spec: LidarSpec | None,
        goal_format: str,
        max_goal_distance: float | None,
        scan_key: str,
        goal_key: str,
        prev_action_key: str,
        prev_action_source: str,
        reset_action: int | None,
    ) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise ObservationSpaceError(
                f"{where}: expected a Dict observation with {scan_key!r} and {goal_key!r} "
                f"entries, got {observation_space}"
            )
        self.lidar_spec = resolve_lidar_spec(env, lidar_spec, where)
        box_entry(
            dict_key(observation_space, scan_key, where),
            f"observation[{scan_key!r}]",
            where,
            self.lidar_spec.n_beams,
        )
        goal_space = box_entry(
            dict_key(observation_space, goal_key, where), f"observation[{goal_key!r}]", where, 2
        )
        check_goal_format(goal_format, where)
        limit = check_max_distance(max_goal_distance, where)
        probe = _SpacesOnly(observation_space, action_space)
        self.track, bounds, self.reset_action = prev_action_plan(
            probe,
            prev_action_key,
            prev_action_source,
            reset_action,
            where,  # type: ignore[arg-type]
        )
        self.stack = FeatureStack(
            num_envs,
            self.lidar_spec,
            grid_spec,
            history,
            goal_format=goal_format,  # type: ignore[arg-type]
            max_goal_distance=max_goal_distance,
            goal_distance_high=goal_distance_bound(goal_space, goal_format, limit),
            action_bounds=bounds,
        )
        self.scan_key, self.goal_key, self.prev_key = scan_key, goal_key, prev_action_key


class _SpacesOnly:
    """Stand-in env exposing just the spaces, for :func:`prev_action_plan` on vector envs."""

    def __init__(self, observation_space: spaces.Space[Any], action_space: spaces.Space[Any]):
        self.observation_space = observation_space
        self.action_space = action_space


class NavigationFeatureObservation(
    gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs
):
    """The paper's navigation state as one flat float32 vector.

    ## Description

    The composition of :class:`~msviper_gym.wrappers.OccupancyGridObservation`,
    :class:`~msviper_gym.wrappers.GridHistoryObservation`,
    :class:`~msviper_gym.wrappers.GoalPolarObservation` and
    :class:`~msviper_gym.wrappers.PreviousActionObservation`, flattened in the paper's order:

    ============================  ==========================================  ==============
    entries (defaults)            feature                                     layout group
    ============================  ==========================================  ==============
    0–69, 70–139, 140–209         grid at lag 0, 1, 2; cell ``ring*10+sector``  ``grid``
    210                           goal distance (m)                           ``goal``
    211                           goal angle (rad, [-π, π], + = left)         ``goal``
    212                           previous action id                          ``prev_action``
    ============================  ==========================================  ==============

    At reset every lag holds the first grid. It is computed by a one-env
    :class:`~msviper_gym.wrappers.FeatureStack`, the same code that batched envs use, so the
    single and the batched features are identical.

    ## Observation Space

    ``Box(low, high, (history * n_cells + 3,), float32)`` with exact bounds: cells in [0, 1],
    distance in ``[0, d_max]`` (``d_max`` from the env's goal space and ``max_goal_distance``),
    angle in [-π, π], previous action between the first and last action id.

    ## Arguments

    * ``env`` - an env whose observation is a ``Dict`` with a ``scan`` Box ``(n_beams,)``, a
      ``goal`` Box ``(2,)`` and optionally a ``prev_action`` (a ``Discrete``); without one the
      wrapper tracks the actions (then the action space must be ``Discrete``).
    * ``grid_spec`` - rings and sectors (default: the paper's 7 × 10).
    * ``history`` - grids kept (default 3).
    * ``lidar_spec`` - lidar geometry when the env declares none (``env.unwrapped.lidar_spec``).
    * ``goal_format`` - ``"polar"`` (default) or ``"cartesian"`` goals, as
      :class:`~msviper_gym.wrappers.GoalPolarObservation`; ``max_goal_distance`` clips.
    * ``scan_key``, ``goal_key``, ``prev_action_key`` - the Dict keys.
    * ``prev_action_source``, ``reset_action`` - as ``source`` and ``reset_action`` of
      :class:`~msviper_gym.wrappers.PreviousActionObservation`.

    ## Attributes

    * ``feature_layout`` - the :class:`~msviper_gym.layout.FeatureLayout` (213 records).
    * ``feature_stack`` - the underlying one-env :class:`~msviper_gym.wrappers.FeatureStack`.

    ## Version History

    * v0: initial version.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        grid_spec: GridSpec | None = None,
        history: int = 3,
        *,
        lidar_spec: LidarSpec | None = None,
        goal_format: Literal["polar", "cartesian"] = "polar",
        max_goal_distance: float | None = None,
        scan_key: str = "scan",
        goal_key: str = "goal",
        prev_action_key: str = "prev_action",
        prev_action_source: Literal["auto", "observation", "track"] = "auto",
        reset_action: int | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self,
            grid_spec=grid_spec,
            history=history,
            lidar_spec=lidar_spec,
            goal_format=goal_format,
            max_goal_distance=max_goal_distance,
            scan_key=scan_key,
            goal_key=goal_key,
            prev_action_key=prev_action_key,
            prev_action_source=prev_action_source,
            reset_action=reset_action,
        )
        gym.Wrapper.__init__(self, env)
        self._plan = _Plan(
            env,
            env.observation_space,
            env.action_space,
            1,
            type(self).__name__,
            grid_spec=grid_spec,
            history=history,
            lidar_spec=lidar_spec,
            goal_format=goal_format,
            max_goal_distance=max_goal_distance,
            scan_key=scan_key,
            goal_key=goal_key,
            prev_action_key=prev_action_key,
            prev_action_source=prev_action_source,
            reset_action=reset_action,
        )
        self.feature_stack = self._plan.stack
        self.feature_layout = self.feature_stack.feature_layout
        self.grid_spec = self.feature_stack.grid_spec
        self.lidar_spec = self.feature_stack.lidar_spec
        self.history = self.feature_stack.history
        self.observation_space = self.feature_stack.single_observation_space
        self._rows = np.zeros(1, dtype=np.int64)
        self._reset_flag = np.ones(1, dtype=np.bool_)
        self._step_flag = np.zeros(1, dtype=np.bool_)
        self._prev = np.zeros(1, dtype=np.float64)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the env; every grid lag becomes the first grid."""
        obs, info = self.env.reset(seed=seed, options=options)
        if self._plan.track:
            self._prev[0] = self._plan.reset_action
        return self._features(obs, self._reset_flag), info

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env and advance the feature history by one step."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._plan.track:
            self._prev[0] = float(np.asarray(action).reshape(()))
        return self._features(obs, self._step_flag), reward, terminated, truncated, info

    def _features(self, obs: Any, flag: np.ndarray) -> np.ndarray:
        plan = self._plan
        scan = np.asarray(obs[plan.scan_key])
        goal = np.asarray(obs[plan.goal_key])
        if plan.track:
            prev = self._prev
        else:
            self._prev[0] = float(np.asarray(obs[plan.prev_key]).reshape(()))
            prev = self._prev
        self.feature_stack._update(self._rows, flag, scan.reshape(1, -1), goal.reshape(1, -1), prev)
        return self.feature_stack._obs[0].copy()


class NavigationFeatureVectorObservation(VectorWrapper, gym.utils.RecordConstructorArgs):
    """:class:`NavigationFeatureObservation` for a vector env, one batched call per step.

    ## Description

    Gives each sub-env exactly the features that ``NavigationFeatureObservation`` would give
    it, from one :class:`~msviper_gym.wrappers.FeatureStack` of ``num_envs`` rows. Autoreset is
    handled: in ``NEXT_STEP`` mode (Gymnasium's default) a sub-env that ended on the previous
    step returns a reset observation, and its history is refilled; in ``DISABLED`` mode,
    ``reset(options={"reset_mask": mask})`` resets only the masked rows. ``SAME_STEP`` mode is
    not supported (its final observations would stay raw).

    ## Observation Space

    ``single_observation_space`` is the Box of ``NavigationFeatureObservation``;
    ``observation_space`` its ``(num_envs, n_features)`` batch.

    ## Arguments

    As :class:`NavigationFeatureObservation`, with ``env`` a ``gymnasium.vector.VectorEnv``
    whose single observation space is such a ``Dict``.

    ## Version History

    * v0: initial version.
    """

    def __init__(
        self,
        env: VectorEnv,
        grid_spec: GridSpec | None = None,
        history: int = 3,
        *,
        lidar_spec: LidarSpec | None = None,
        goal_format: Literal["polar", "cartesian"] = "polar",
        max_goal_distance: float | None = None,
        scan_key: str = "scan",
        goal_key: str = "goal",
        prev_action_key: str = "prev_action",
        prev_action_source: Literal["auto", "observation", "track"] = "auto",
        reset_action: int | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self,
            grid_spec=grid_spec,
            history=history,
            lidar_spec=lidar_spec,
            goal_format=goal_format,
            max_goal_distance=max_goal_distance,
            scan_key=scan_key,
            goal_key=goal_key,
            prev_action_key=prev_action_key,
            prev_action_source=prev_action_source,
            reset_action=reset_action,
        )
        VectorWrapper.__init__(self, env)
        where = type(self).__name__
        mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        mode = AutoresetMode(mode) if isinstance(mode, str) else mode
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED):
            raise ObservationSpaceError(
                f"{where}: autoreset_mode {mode} is not supported; expected NEXT_STEP or DISABLED"
            )
        self.autoreset_mode = mode
        self._plan = _Plan(
            _VectorProbe(env),
            env.single_observation_space,
            env.single_action_space,
            env.num_envs,
            where,
            grid_spec=grid_spec,
            history=history,
            lidar_spec=lidar_spec,
            goal_format=goal_format,
            max_goal_distance=max_goal_distance,
            scan_key=scan_key,
            goal_key=goal_key,
            prev_action_key=prev_action_key,
            prev_action_source=prev_action_source,
            reset_action=reset_action,
        )
        self.feature_stack = self._plan.stack
        self.feature_layout = self.feature_stack.feature_layout
        self.single_observation_space = self.feature_stack.single_observation_space
        self.observation_space = self.feature_stack.observation_space
        n = env.num_envs
        self._ended = np.zeros(n, dtype=np.bool_)
        self._prev = np.full(n, float(self._plan.reset_action))

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all sub-envs, or those in ``options["reset_mask"]``."""
        # Read the mask first: SyncVectorEnv pops it from ``options``.
        mask = None if options is None else options.get("reset_mask")
        obs, info = self.env.reset(seed=seed, options=options)
        rows = np.arange(self.num_envs) if mask is None else np.flatnonzero(np.asarray(mask))
        plan = self._plan
        if plan.track:
            self._prev[rows] = plan.reset_action
        else:
            self._prev[:] = np.asarray(obs[plan.prev_key], dtype=np.float64).reshape(-1)
        self._ended[rows] = False
        scans = np.asarray(obs[plan.scan_key])[rows]
        goals = np.asarray(obs[plan.goal_key])[rows]
        features = self.feature_stack.reset(rows, scans, goals, self._prev[rows])
        return features, info

    def step(self, actions: Any) -> tuple[np.ndarray, Any, Any, Any, dict[str, Any]]:
        """Step all sub-envs; sub-envs that autoreset this step start a fresh history."""
        obs, rewards, terminations, truncations, info = self.env.step(actions)
        plan = self._plan
        restarted = (
            self._ended.copy()
            if self.autoreset_mode == AutoresetMode.NEXT_STEP
            else np.zeros(self.num_envs, dtype=np.bool_)
        )
        if plan.track:
            self._prev[:] = np.asarray(actions, dtype=np.float64).reshape(-1)
            self._prev[restarted] = plan.reset_action
        else:
            self._prev[:] = np.asarray(obs[plan.prev_key], dtype=np.float64).reshape(-1)
        features = self.feature_stack.step(
            obs[plan.scan_key], obs[plan.goal_key], self._prev, reset_mask=restarted
        )
        self._ended = np.logical_or(terminations, truncations)
        return features, rewards, terminations, truncations, info


class _VectorProbe:
    """Lets :func:`resolve_lidar_spec` see a vector env's (or its first sub-env's) lidar spec."""

    def __init__(self, env: VectorEnv) -> None:
        spec = getattr(env.unwrapped, "lidar_spec", None)
        if spec is None:
            subs = getattr(env.unwrapped, "envs", None)
            if isinstance(subs, (list, tuple)) and subs:
                spec = getattr(subs[0].unwrapped, "lidar_spec", None)
        self.unwrapped = self
        self.lidar_spec = spec
