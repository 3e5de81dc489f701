"""The batched indoor simulation with episode bookkeeping, shared by the single and vector env.

:class:`IndoorSimulation` owns a :class:`~.world.WorldBatch` of ``N`` worlds and everything an
episode needs on top of the physics: which scenario each world runs, its step counter and time
limit, the previous goal distance (for the progress reward), the travelled path, the previous
action, sensor noise, the raw observation arrays and the per-step info. :class:`~.env.IndoorEnv`
is a simulation of one world, :class:`~.vector.IndoorVectorEnv` one of ``N``; both call exactly
the same code with the same random generators, so their trajectories agree bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from numba import njit
from numpy.typing import NDArray

from msviper_gym.actions import STOP_ACTION, ActionTable, action_table
from msviper_gym.envs._actions import InvalidActionError, check_action, check_actions
from msviper_gym.envs.indoor.generator import sample_layout
from msviper_gym.envs.indoor.lidar import beam_tables
from msviper_gym.envs.indoor.scenarios import ScenarioError, ScenarioSet
from msviper_gym.envs.indoor.world import WorldBatch, WorldLayout
from msviper_gym.sensors import LidarSpec

# The action checks are shared (``msviper_gym.envs._actions``); they stay importable from here.
__all__ = [
    "IndoorSimulation",
    "InvalidActionError",
    "check_action",
    "check_actions",
    "raw_observation_space",
]


def raw_observation_space(lidar: LidarSpec, n_actions: int, max_goal_distance: float) -> spaces.Dict:
    """The raw Dict observation space: ``scan``, ``goal`` (distance, angle), ``prev_action``."""
    return spaces.Dict(
        {
            "scan": spaces.Box(0.0, lidar.max_range, (lidar.n_beams,), dtype=np.float32),
            "goal": spaces.Box(
                low=np.array([0.0, -np.pi], dtype=np.float32),
                high=np.array([max_goal_distance, np.pi], dtype=np.float32),
                dtype=np.float32,
            ),
            "prev_action": spaces.Discrete(n_actions),
        }
    )


@njit(cache=True)
def _commands(mask: NDArray[np.bool_], actions: NDArray[np.int64],
              table: NDArray[np.float64], command: NDArray[np.float64]) -> int:
    """Look up (v, ω) of each masked action; return the first bad row, or -1."""
    n = table.shape[0]
    for b in range(mask.shape[0]):
        if mask[b]:
            a = actions[b]
            if a < 0 or a >= n:
                return b
            command[b, 0] = table[a, 0]
            command[b, 1] = table[a, 1]
    return -1


@njit(cache=True)
def _bookkeep(
    mask: NDArray[np.bool_], actions: NDArray[np.int64], goal_polar: NDArray[np.float64],
    collided: NDArray[np.bool_], velocity: NDArray[np.float64], goal_radius: NDArray[np.float64],
    steps: NDArray[np.int64], max_steps: NDArray[np.int64], prev_distance: NDArray[np.float64],
    path_length: NDArray[np.float64], prev_action: NDArray[np.int64],
    reached: NDArray[np.bool_], timeout: NDArray[np.bool_], constants: NDArray[np.float64],
    scan64: NDArray[np.float64], scan32: NDArray[np.float32], goal_obs: NDArray[np.float32],
    reward: NDArray[np.float64], terminated: NDArray[np.bool_], truncated: NDArray[np.bool_],
) -> None:
    """Rewards, episode ends, episode statistics and observations after a physics step.

    ``constants`` = (goal reward, collision reward, progress factor, step reward, dt,
    largest goal distance). Rows outside ``mask`` get reward 0 and both flags False.
    """
    r_goal = constants[0]
    r_collision = constants[1]
    progress = constants[2]
    r_step = constants[3]
    dt = constants[4]
    max_goal = constants[5]
    for b in range(mask.shape[0]):
        if not mask[b]:
            reward[b] = 0.0
            terminated[b] = False
            truncated[b] = False
            continue
        dist = goal_polar[b, 0]
        hit = collided[b]
        arrived = dist < goal_radius[b] and not hit
        steps[b] += 1
        ended = hit or arrived
        if hit:
            reward[b] = r_collision
        elif arrived:
            reward[b] = r_goal
        else:
            reward[b] = progress * (prev_distance[b] - dist) + r_step
        terminated[b] = ended
        truncated[b] = steps[b] >= max_steps[b] and not ended
        path_length[b] += abs(velocity[b, 0]) * dt
        prev_distance[b] = dist
        prev_action[b] = actions[b]
        reached[b] = arrived
        timeout[b] = truncated[b]
        for k in range(scan64.shape[1]):
            scan32[b, k] = scan64[b, k]
        goal_obs[b, 0] = min(dist, max_goal)
        goal_obs[b, 1] = goal_polar[b, 1]


class IndoorSimulation:
    """``N`` indoor worlds plus their episodes (see the module docstring).

    Parameters
    ----------
    num_envs:
        Number of worlds.
    scenarios:
        The parsed scenario file.
    scenario:
        The scenario every world starts with (each world can switch at its own reset).
    action_set:
        ``"expanded"`` (15 actions) or ``"standard"`` (6).
    lidar:
        The lidar geometry; ``None`` takes it from the scenario file.
    lidar_noise_std, lidar_dropout:
        Gaussian range noise (m) and beam dropout probability; ``None`` takes the file's.
    max_episode_steps:
        Optional cap on every scenario's time limit (in steps).
    """

    def __init__(
        self,
        num_envs: int,
        scenarios: ScenarioSet,
        scenario: str,
        *,
        action_set: str = "expanded",
        lidar: LidarSpec | None = None,
        lidar_noise_std: float | None = None,
        lidar_dropout: float | None = None,
        max_episode_steps: int | None = None,
    ) -> None:
        self.num_envs = int(num_envs)
        self.scenarios = scenarios
        scenarios.get(scenario)  # validate the name early
        self.action_table: ActionTable = action_table(action_set)
        self.lidar_spec: LidarSpec = lidar if lidar is not None else scenarios.lidar.spec()
        self.noise_std = float(scenarios.lidar.noise_std if lidar_noise_std is None else lidar_noise_std)
        self.dropout = float(scenarios.lidar.dropout if lidar_dropout is None else lidar_dropout)
        if not self.noise_std >= 0.0:
            raise ScenarioError(f"lidar_noise_std must be >= 0, got {lidar_noise_std!r}")
        if not 0.0 <= self.dropout <= 1.0:
            raise ScenarioError(f"lidar_dropout must be in [0, 1], got {lidar_dropout!r}")
        if max_episode_steps is not None and int(max_episode_steps) < 1:
            raise ScenarioError(f"max_episode_steps must be >= 1, got {max_episode_steps!r}")
        self.step_cap = None if max_episode_steps is None else int(max_episode_steps)

        robot = scenarios.robot
        self.robot = robot
        self.rewards = scenarios.rewards
        self.robot_params = robot.as_array()
        self.crowd_params = scenarios.social_force.as_array()
        self.beam_cos, self.beam_sin, self.lidar_params = beam_tables(self.lidar_spec)
        self.velocity_table = self.action_table.velocities(robot.max_linear, robot.max_angular)
        self.max_goal_distance = float(np.float32(scenarios.max_goal_distance()))

        n = self.num_envs
        self.world = WorldBatch(n, self.lidar_spec.n_beams, scenarios.capacity())
        self.scenario_names: list[str] = [scenario] * n
        self.steps = np.zeros(n, dtype=np.int64)
        self.max_steps = np.ones(n, dtype=np.int64)
        self.goal_radius = np.zeros(n)
        self.prev_distance = np.zeros(n)
        self.path_length = np.zeros(n)
        self.prev_action = np.full(n, STOP_ACTION, dtype=np.int64)
        self.scan = np.zeros((n, self.lidar_spec.n_beams), dtype=np.float32)
        self.goal_obs = np.zeros((n, 2), dtype=np.float32)
        self.reached = np.zeros(n, dtype=np.bool_)
        self.timeout = np.zeros(n, dtype=np.bool_)
        self._all = np.ones(n, dtype=np.bool_)
        self._none = np.zeros(n, dtype=np.bool_)
        self._command = np.zeros((n, 2))
        self._reward = np.zeros(n)
        self._terminated = np.zeros(n, dtype=np.bool_)
        self._truncated = np.zeros(n, dtype=np.bool_)
        rw = self.rewards
        self._reward_constants = np.array(
            [rw.goal, rw.collision, rw.progress, rw.step, robot.dt, self.max_goal_distance]
        )

    # ------------------------------------------------------------------------------------------
    def observation_space(self) -> spaces.Dict:
        """The raw observation space of one world."""
        return raw_observation_space(self.lidar_spec, self.action_table.n, self.max_goal_distance)

    def set_scenario(self, index: int, name: str) -> None:
        """Make world ``index`` run scenario ``name`` from its next reset on."""
        self.scenarios.get(name)
        self.scenario_names[index] = name

    def reset(
        self,
        indices: Sequence[int],
        rngs: Sequence[np.random.Generator],
        layouts: Sequence[WorldLayout | None] | None = None,
    ) -> None:
        """Start a new episode in each world of ``indices`` (drawing its world from its rng)."""
        mask = self._none.copy()
        for k, i in enumerate(indices):
            scenario = self.scenarios.get(self.scenario_names[i])
            layout = layouts[k] if layouts is not None else None
            if layout is None:
                layout = sample_layout(scenario, self.robot, rngs[k])
            self.world.load(i, layout)
            limit = scenario.max_steps(self.robot.dt)
            self.max_steps[i] = limit if self.step_cap is None else min(limit, self.step_cap)
            self.goal_radius[i] = scenario.goal_radius
            mask[i] = True
        self.world.sense(mask, self.robot_params, self.beam_cos, self.beam_sin, self.lidar_params)
        self.steps[mask] = 0
        self.path_length[mask] = 0.0
        self.prev_action[mask] = STOP_ACTION
        self.prev_distance[mask] = self.world.goal_polar[mask, 0]
        self.reached[mask] = False
        self.timeout[mask] = False
        self._observe(mask, indices, rngs)

    def step(
        self,
        actions: NDArray[np.integer],
        rngs: Sequence[np.random.Generator],
        mask: NDArray[np.bool_] | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]]:
        """Advance the worlds of ``mask`` (all by default) by one action each.

        Returns ``(reward, terminated, truncated)`` for all ``N`` worlds (rows outside ``mask``
        are 0 / False). The arrays are buffers of the simulation, overwritten by the next
        step: copy them to keep them.
        """
        if mask is None:
            mask = self._all
        actions = np.asarray(actions, dtype=np.int64)
        bad = _commands(mask, actions, self.velocity_table, self._command)
        if bad >= 0:
            raise InvalidActionError(
                f"action {int(actions[bad])} (env {bad}) is outside the "
                f"{self.action_table.name!r} action set (ids 0..{self.action_table.n - 1})"
            )
        world = self.world
        world.step(mask, self._command, self.robot_params, self.crowd_params, self.beam_cos,
                   self.beam_sin, self.lidar_params)
        _bookkeep(mask, actions, world.goal_polar, world.collided, world.velocity,
                  self.goal_radius, self.steps, self.max_steps, self.prev_distance,
                  self.path_length, self.prev_action, self.reached, self.timeout,
                  self._reward_constants, world.scan, self.scan, self.goal_obs, self._reward,
                  self._terminated, self._truncated)
        if self.noise_std > 0.0 or self.dropout > 0.0:
            rows = np.flatnonzero(mask)
            self._add_noise(rows, [rngs[i] for i in rows])
        return self._reward, self._terminated, self._truncated

    def _observe(self, mask: NDArray[np.bool_], rows: Sequence[int],
                 rngs: Sequence[np.random.Generator]) -> None:
        """Write the observation rows of ``mask`` after a reset."""
        world = self.world
        self.scan[mask] = world.scan[mask]
        self.goal_obs[mask, 0] = np.minimum(world.goal_polar[mask, 0], self.max_goal_distance)
        self.goal_obs[mask, 1] = world.goal_polar[mask, 1]
        if self.noise_std > 0.0 or self.dropout > 0.0:
            self._add_noise(rows, rngs)

    def _add_noise(self, rows: Sequence[int], rngs: Sequence[np.random.Generator]) -> None:
        """Replace the scans of ``rows`` by noisy ones, each drawn from its env's generator."""
        max_range = self.lidar_spec.max_range
        n_beams = self.lidar_spec.n_beams
        for i, rng in zip(rows, rngs, strict=True):
            scan = self.world.scan[i]
            if self.noise_std > 0.0:
                scan = np.clip(scan + rng.normal(0.0, self.noise_std, n_beams), 0.0, max_range)
            if self.dropout > 0.0:
                scan = np.where(rng.random(n_beams) < self.dropout, max_range, scan)
            self.scan[i] = scan

    # ------------------------------------------------------------------------------------------
    def info(self, i: int) -> dict[str, Any]:
        """The info dict of world ``i`` after its latest reset or step."""
        world = self.world
        v = float(world.velocity[i, 0])
        return {
            "is_success": bool(self.reached[i]),
            "collision": bool(world.collided[i]),
            "timeout": bool(self.timeout[i]),
            "path_length": float(self.path_length[i]),
            "min_ped_distance": float(world.min_ped[i]),
            "goal_distance": float(world.goal_polar[i, 0]),
            "executed_velocity": world.velocity[i].copy(),
            "stopped": abs(v) < self.robot.stop_threshold,
            "scenario": self.scenario_names[i],
        }

    def batch_info(self) -> dict[str, Any]:
        """The info of all worlds in Gymnasium's vector format (arrays plus ``_key`` masks)."""
        world = self.world
        info: dict[str, Any] = {
            "is_success": self.reached.copy(),
            "collision": world.collided.copy(),
            "timeout": self.timeout.copy(),
            "path_length": self.path_length.copy(),
            "min_ped_distance": world.min_ped.copy(),
            "goal_distance": world.goal_polar[:, 0].copy(),
            "executed_velocity": world.velocity.copy(),
            "stopped": np.abs(world.velocity[:, 0]) < self.robot.stop_threshold,
            "scenario": np.array(self.scenario_names, dtype=object),
        }
        mask = np.ones(self.num_envs, dtype=np.bool_)
        for key in list(info):
            info[f"_{key}"] = mask
        return info
