"""``IndoorVectorEnv``: ``N`` indoor worlds stepped together by one vectorized kernel call."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from msviper_gym.actions import ActionTable
from msviper_gym.envs._navigation import RENDER_MODES, check_render_mode
from msviper_gym.envs._options import check_options, check_render_size
from msviper_gym.envs.indoor.scenarios import ScenarioSet, load_scenarios
from msviper_gym.envs.indoor.sim import IndoorSimulation, check_actions
from msviper_gym.errors import MsviperError
from msviper_gym.sensors import LidarSpec

__all__ = ["IndoorVectorEnv"]

_RESET_OPTIONS = ("scenario", "reset_mask")


class VectorArgumentError(MsviperError, ValueError):
    """A seed list, reset mask or scenario list that does not fit the number of envs."""


class IndoorVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`~msviper_gym.envs.indoor.IndoorEnv` in one batch.

    ## Description

    All worlds live in one struct-of-arrays :class:`~msviper_gym.envs.indoor.world.WorldBatch`
    and advance in a single numba call per step; only resets run per world. Each sub-env ``i``
    owns its random generator, seeded exactly as ``IndoorEnv.reset(seed=...)`` seeds its
    ``np_random``, so with seeds ``s, s+1, …`` the batch reproduces the trajectories of ``N``
    single envs seeded ``s, s+1, …`` bit for bit (observations, rewards, flags).

    ## Autoreset

    ``metadata["autoreset_mode"]`` is ``AutoresetMode.NEXT_STEP`` (Gymnasium's default): after
    a sub-env terminates or truncates, its next ``step`` ignores its action and returns the
    first observation of a new episode with reward 0 and both flags False, exactly as
    ``SyncVectorEnv`` does. The scenario chosen for a sub-env sticks across autoresets.

    ## Observation and Action Spaces

    ``single_observation_space`` is ``IndoorEnv``'s raw ``Dict`` (``scan``, ``goal``,
    ``prev_action``); ``observation_space`` its batch: ``scan (N, n_beams)`` float32,
    ``goal (N, 2)`` float32, ``prev_action (N,)`` int64. ``single_action_space`` is
    ``Discrete(15)`` (or 6), ``action_space`` ``MultiDiscrete([n] * N)``. For the paper's
    213-feature observation use :func:`~msviper_gym.envs.indoor.make_indoor_vector_env` (the
    registered vector entry point), which wraps this in
    :class:`~msviper_gym.wrappers.NavigationFeatureVectorObservation`.

    ## Info

    Gymnasium's vector format: every key of ``IndoorEnv``'s info as an array of ``N`` (``scenario``
    an object array of names, ``executed_velocity`` ``(N, 2)``), each with its ``_key`` mask.

    ## Arguments

    ``num_envs`` plus every argument of ``IndoorEnv`` (``scenario``, ``action_set``,
    ``scenario_file``, ``lidar``, ``lidar_noise_std``, ``lidar_dropout``, ``max_episode_steps``,
    ``render_mode``, ``render_size``, ``render_beams``, ``render_grid``). ``reset`` accepts
    ``seed`` (an int ``s`` → ``s, s+1, …``, a list of ``N`` seeds or ``None``) and ``options``
    ``scenario`` (one name, or a list of ``N`` names / ``None``) and ``reset_mask`` (a bool
    array of ``N``: reset only those sub-envs). ``render()`` returns a tuple of ``N`` frames.

    ## Version History

    * v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": RENDER_MODES,
        "render_fps": 10,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str = "pedestrians",
        *,
        action_set: str = "expanded",
        scenario_file: str | Path | ScenarioSet | None = None,
        lidar: LidarSpec | None = None,
        lidar_noise_std: float | None = None,
        lidar_dropout: float | None = None,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        render_size: int = 480,
        render_beams: bool = True,
        render_grid: bool = False,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise VectorArgumentError(f"num_envs must be an int >= 1, got {num_envs!r}")
        check_render_mode(render_mode)
        self.num_envs = int(num_envs)
        self.scenarios: ScenarioSet = load_scenarios(scenario_file)
        self.sim = IndoorSimulation(
            self.num_envs,
            self.scenarios,
            scenario,
            action_set=action_set,
            lidar=lidar,
            lidar_noise_std=lidar_noise_std,
            lidar_dropout=lidar_dropout,
            max_episode_steps=max_episode_steps,
        )
        self.lidar_spec: LidarSpec = self.sim.lidar_spec
        self.action_table: ActionTable = self.sim.action_table
        self.robot = self.scenarios.robot
        self.single_observation_space = self.sim.observation_space()
        self.single_action_space = spaces.Discrete(self.action_table.n)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = render_mode
        self._render_options = {
            "size": check_render_size(render_size), "beams": render_beams, "grid": render_grid
        }
        self._viewer: Any = None
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._seeds: list[int | None] = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._started = False

    # ------------------------------------------------------------------------------------------
    @property
    def dt(self) -> float:
        """Simulated seconds per step (the robot's control period)."""
        return float(self.robot.dt)

    @property
    def scenario_names(self) -> list[str]:
        """The scenario of each sub-env's current (or next) episode."""
        return list(self.sim.scenario_names)

    @property
    def rngs(self) -> list[np.random.Generator]:
        """Each sub-env's random generator (created unseeded on first use)."""
        for i, rng in enumerate(self._rngs):
            if rng is None:
                self._rngs[i], self._seeds[i] = seeding.np_random()
        return self._rngs  # type: ignore[return-value]

    def _obs(self) -> dict[str, np.ndarray]:
        sim = self.sim
        return {
            "goal": sim.goal_obs.copy(),
            "prev_action": sim.prev_action.copy(),
            "scan": sim.scan.copy(),
        }

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Reset every sub-env (or those of ``options["reset_mask"]``); see the class docstring."""
        opts = check_options(options, _RESET_OPTIONS)
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)  # type: ignore[arg-type]
            if len(seeds) != n:
                raise VectorArgumentError(
                    f"a list of seeds must have num_envs={n} entries, got {len(seeds)}"
                )
        mask = opts.get("reset_mask")
        if mask is None:
            rows = list(range(n))
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_:
                raise VectorArgumentError(
                    f"options['reset_mask'] must be a bool array of shape ({n},), got "
                    f"{mask.dtype} {mask.shape}"
                )
            rows = np.flatnonzero(mask).tolist()
        scenario = opts.get("scenario")
        if scenario is not None:
            names = [scenario] * n if isinstance(scenario, str) else list(scenario)
            if len(names) != n:
                raise VectorArgumentError(
                    f"options['scenario'] must be a name or a list of num_envs={n} names, got "
                    f"{len(names)} names"
                )
            for i in rows:
                if names[i] is not None:
                    self.sim.set_scenario(i, names[i])
        for i in rows:
            if seeds[i] is not None:
                self._rngs[i], self._seeds[i] = seeding.np_random(seeds[i])
        rngs = self.rngs
        self.sim.reset(rows, [rngs[i] for i in rows])
        self._autoreset[rows] = False
        self._started = True
        return self._obs(), self.sim.batch_info()

    def step(
        self, actions: Any
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-env; those that ended on the previous step reset instead."""
        if not self._started:
            from gymnasium.error import ResetNeeded

            raise ResetNeeded("call reset() before step()")
        actions = check_actions(
            actions, self.action_table.n, self.num_envs, self.action_table.name
        )
        rngs = self.rngs
        restart = self._autoreset
        if restart.any():
            active = ~restart
            reward, terminated, truncated = self.sim.step(actions, rngs, active)
            rows = np.flatnonzero(restart).tolist()
            self.sim.reset(rows, [rngs[i] for i in rows])
        else:
            reward, terminated, truncated = self.sim.step(actions, rngs)
        reward, terminated, truncated = reward.copy(), terminated.copy(), truncated.copy()
        self._autoreset = terminated | truncated
        if self.render_mode == "human":
            self.render()
        return self._obs(), reward, terminated, truncated, self.sim.batch_info()

    def render(self) -> tuple[np.ndarray, ...] | None:
        """A tuple of ``N`` RGB frames (``"rgb_array"``), or the first world in a window."""
        if self.render_mode is None:
            return None
        from msviper_gym.envs.indoor.render import render_frame, show_frame

        if self.render_mode == "rgb_array":
            return tuple(render_frame(self.sim, i, **self._render_options) for i in range(self.num_envs))
        frame = render_frame(self.sim, 0, **self._render_options)
        self._viewer = show_frame(self._viewer, frame, self.metadata["render_fps"])
        return None

    def close_extras(self, **kwargs: Any) -> None:
        """Close the pygame window, if any."""
        if self._viewer is not None:
            from msviper_gym.envs.indoor.render import close_viewer

            close_viewer(self._viewer)
            self._viewer = None
