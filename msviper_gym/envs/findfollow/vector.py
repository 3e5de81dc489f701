"""``FindFollowVectorEnv``: ``N`` warehouses stepped together by one vectorized kernel call."""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from msviper_gym.actions import ActionTable
from msviper_gym.envs._navigation import RENDER_MODES, check_render_mode
from msviper_gym.envs._options import check_render_size
from msviper_gym.envs.findfollow.scenarios import ScenarioSet, load_scenarios
from msviper_gym.envs.findfollow.sim import FindFollowSimulation
from msviper_gym.envs.indoor.vector import IndoorVectorEnv, VectorArgumentError
from msviper_gym.sensors import LidarSpec

__all__ = ["FindFollowVectorEnv"]


class FindFollowVectorEnv(IndoorVectorEnv):
    """``num_envs`` copies of :class:`~msviper_gym.envs.findfollow.FindFollowEnv` in one batch.

    ## Description

    All warehouses live in one struct-of-arrays world batch and advance in one numba call per
    step (the indoor env's world kernel, then the find-and-follow kernel); only resets
    run per world. Resetting, seeding, autoreset and the reset options are those of
    :class:`~msviper_gym.envs.indoor.IndoorVectorEnv` (this class is one, with the
    find-and-follow simulation): sub-env ``i`` owns its random generator, seeded exactly as
    ``FindFollowEnv.reset(seed=...)`` seeds its ``np_random``, so with seeds ``s, s+1, …`` the
    batch reproduces ``N`` single envs seeded ``s, s+1, …`` bit for bit.

    ## Autoreset

    ``AutoresetMode.NEXT_STEP`` (Gymnasium's default), as ``SyncVectorEnv``.

    ## Observation and Action Spaces

    ``single_observation_space`` is ``FindFollowEnv``'s raw ``Dict``; ``observation_space`` its
    batch. For the 213 features use
    :func:`~msviper_gym.envs.findfollow.make_findfollow_vector_env` (the registered vector
    entry point).

    ## Info

    Every key of ``FindFollowEnv``'s info as an array of ``N`` (``scenario`` and
    ``goal_source`` object arrays of names, ``executed_velocity`` ``(N, 2)``), each with its
    ``_key`` mask.

    ## Arguments

    ``num_envs`` plus every argument of ``FindFollowEnv``. ``reset`` accepts ``seed`` (an int
    ``s`` → ``s, s+1, …``, a list of ``N`` seeds or ``None``) and ``options`` ``scenario`` (one
    name or a list of ``N``) and ``reset_mask``. ``render()`` returns a tuple of ``N`` frames.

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
        scenario: str = "follow",
        *,
        action_set: str = "expanded",
        scenario_file: str | Path | ScenarioSet | None = None,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        render_size: int = 480,
        render_beams: bool = False,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise VectorArgumentError(f"num_envs must be an int >= 1, got {num_envs!r}")
        check_render_mode(render_mode)
        self.num_envs = int(num_envs)
        self.scenarios: ScenarioSet = load_scenarios(scenario_file)  # type: ignore[assignment]
        self.sim = FindFollowSimulation(  # type: ignore[assignment]
            self.num_envs, self.scenarios, scenario, action_set=action_set,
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
        self._render_options = {"size": check_render_size(render_size), "beams": render_beams}
        self._viewer: Any = None
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._seeds: list[int | None] = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._started = False

    def render(self) -> tuple[np.ndarray, ...] | None:
        """A tuple of ``N`` RGB frames (``"rgb_array"``), or the first world in a window."""
        if self.render_mode is None:
            return None
        from msviper_gym.envs.findfollow.render import render_frame
        from msviper_gym.envs.indoor.render import show_frame

        if self.render_mode == "rgb_array":
            return tuple(render_frame(self.sim, i, **self._render_options) for i in range(self.num_envs))
        frame = render_frame(self.sim, 0, **self._render_options)
        self._viewer = show_frame(self._viewer, frame, self.metadata["render_fps"])
        return None
