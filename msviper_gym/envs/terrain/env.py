"""``TerrainEnv``: a Clearpath Husky driving to a goal over uneven terrain, in pybullet."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace
from pathlib import Path
from typing import Any, ClassVar, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from msviper_gym.actions import EXPANDED_ACTIONS, STOP_ACTION, ActionTable
from msviper_gym.envs._options import check_options
from msviper_gym.envs.terrain.heightfield import Heightfield, sample_goal, sample_heightfield
from msviper_gym.envs.terrain.physics import HuskyState, HuskyWorld
from msviper_gym.envs.terrain.scenarios import ScenarioSet, load_scenarios
from msviper_gym.errors import MsviperError, short_repr, unknown_name_message
from msviper_gym.layout import Feature, FeatureLayout
from msviper_gym.sensors import GridSpec, LidarSpec

__all__ = ["TerrainActionError", "TerrainEnv", "TerrainPhysicsError", "terrain_layout"]

RENDER_MODES = ["rgb_array"]
_RESET_OPTIONS = ("scenario",)


class TerrainActionError(MsviperError, ValueError):
    """An action that is not an id of the terrain env's action table."""


class TerrainPhysicsError(MsviperError, RuntimeError):
    """The physics produced NaN or exploded while an episode was being set up (``reset``).

    During ``step`` a broken physics state ends the episode instead (``info["physics_fault"]``).
    """


class TerrainOptionsError(MsviperError, TypeError):
    """``reset(options=...)`` that is not a dict, or a ``render_size`` that is not a size."""


def terrain_layout(scenarios: ScenarioSet) -> FeatureLayout:
    """The feature layout of the terrain env's observation (see :class:`TerrainEnv`)."""
    term, scan = scenarios.termination, scenarios.height_scan
    rate = scenarios.physics.max_rate
    imu = FeatureLayout.from_names(["roll_rate", "pitch_rate"], "imu", low=-rate, high=rate)
    attitude = FeatureLayout([
        Feature("roll", "attitude", low=-math.pi, high=math.pi),
        Feature("pitch", "attitude", low=-math.pi / 2, high=math.pi / 2),
    ])
    grid = FeatureLayout.grid(
        GridSpec(ring_edges=scan.ring_edges, n_sectors=scan.n_sectors),
        LidarSpec(fov=(math.radians(scan.fov_deg[0]), math.radians(scan.fov_deg[1]))),
        history=1,
        group="elevation",
    )
    elevation = FeatureLayout(replace(f, low=-scan.max_abs, high=scan.max_abs) for f in grid)
    return FeatureLayout.concat(
        FeatureLayout.goal(distance_high=scenarios.max_goal_distance()),
        FeatureLayout.prev_action(bounds=(0, EXPANDED_ACTIONS.n - 1)),
        imu.stacked(term.imu_history),
        attitude,
        elevation,
    )


def _check_action(action: Any, n: int) -> int:
    value = action
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value[()]
    expected = f"expected an integer action id in 0..{n - 1} of the 'expanded' action set"
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise TerrainActionError(f"invalid action {short_repr(action)} ({type(action).__name__}); {expected}")
    if not 0 <= int(value) < n:
        raise TerrainActionError(f"action {int(value)} is out of range; {expected}")
    return int(value)


def _as_slice(index: NDArray[np.intp]) -> slice | NDArray[np.intp]:
    """``index`` as the equal slice when it is a run of consecutive positions (a slice
    assignment is cheaper than a fancy-index one and writes the same cells)."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class TerrainEnv(gym.Env[NDArray[np.float32], np.int64]):
    """Outdoor navigation: drive a Husky to a goal over uneven terrain with little vibration.

    ## Description

    A Clearpath Husky (``husky/husky.urdf`` from ``pybullet_data``, 50 kg, four driven wheels)
    starts at rest in the middle of a square terrain and must reach a goal point some metres
    away. There are no obstacles; the ground is a seeded procedural heightfield (slopes and
    hills, mounds and hollows, rut pairs, rough patches), drawn anew every episode from the
    scenario. The aim is to arrive while keeping the body's vibration low. Physics is pybullet
    in ``DIRECT`` mode; each env owns its own client. This is the paper's third environment;
    its scenarios live in ``envs/terrain.toml``:

    | scenario        | ground                                                              |
    |-----------------|---------------------------------------------------------------------|
    | ``flat``        | level (learn to reach the goal)                                     |
    | ``slopes``      | a 3–10° incline with gentle hills                                   |
    | ``bumps``       | 12–20 mounds and hollows, 2–4 rut pairs, gentle hills               |
    | ``rough``       | rough patches, mounds and ruts on a slope (the benchmark scenario)  |
    | ``washboard``   | rough ground everywhere and 8–12 rut pairs (stress: high vibration) |

    The curriculum is ``flat → slopes → bumps → rough``
    (``env.unwrapped.scenarios.curriculum``); ``washboard`` is the stress scenario.

    ## Action Space

    ``Discrete(15)``: the paper's "Expanded Action Space 2" (:data:`~msviper_gym.actions.
    EXPANDED_ACTIONS`), each a (linear, angular) pair of fractions of 1.0 m/s and 1.0 rad/s
    (``[robot].max_linear``, ``max_angular``). The command becomes a differential drive:
    left/right wheel speeds ``(v ∓ skid · ω · track / 2) / r`` (the Husky skid-steers:
    ``skid = 1.35``, and while turning a wheel grips along its axle with a tenth of its
    friction), each wheel a velocity motor of at most 40 N·m. The robot executes what the
    terrain lets it: ``info["executed_velocity"]`` is the measured (v, ω).

    ## Observation Space

    A flat ``Box`` of ``float32`` described by ``env.feature_layout``
    (a :class:`~msviper_gym.layout.FeatureLayout`; 63 features with the packaged file):

    * ``goal_distance`` (m), ``goal_angle`` (rad, + = left), group ``"goal"``;
    * ``prev_action`` (3 = stop after a reset), group ``"prev_action"``;
    * ``roll_rate``, ``pitch_rate``, ``roll_rate[l1]`` … ``pitch_rate[l3]`` (rad/s, the IMU's
      body-frame rates this step and the 3 before, 0 before the episode began), group ``"imu"``:
      the vibration space ``V_E`` that the vibration detectors find by these names;
    * ``roll``, ``pitch`` (rad), group ``"attitude"``;
    * ``elevation[l0,r{ring},s{sector}]``, group ``"elevation"``: the ground height (m) at the
      centre of each cell of a radial grid (rings ``0, 0.5, 1, 1.5, 2, 3`` m × 10 sectors over
      ±120°, sector 0 rightmost, as the indoor env's occupancy grid; the grid turns with the
      robot's heading and stays level) minus the ground height under the robot, from one batched
      downward ray cast (``rayTestBatch``) that sees only the terrain; clipped to ±3 m, and a
      cell off the terrain reads −3.

    ## Rewards

    From ``[rewards]``: every step ``1.0 × (d_prev − d)`` (metres gained toward the goal)
    − 0.01 − ``vibration`` × V_b (``vibration = 0``: measured, not punished); plus, on the
    step that ends the episode, +20 (goal), −20 (flipped), −10 (stuck) or −20 (off the terrain).
    A physics fault's step earns only ``physics_fault`` (0).

    ## Starting State

    A heightfield and a goal are drawn from the scenario with the env's ``np_random``; the
    start is the terrain centre (levelled within 1 m), the heading the bearing to the goal plus
    ``U(−0.5, 0.5)`` rad. The robot is dropped 5 cm above the ground and settles for 0.5 s.

    ## Episode End

    Termination, at most one reason per episode, in this order of precedence:

    * ``info["physics_fault"]``: the physics gave NaN, or a base speed above 20 m/s or a rate
      above 50 rad/s. The step returns the last valid observation (never NaN), warns, and the
      episode ends; the next ``reset`` rebuilds the pybullet world in a fresh client (NaN can
      poison Bullet's broadphase). During ``reset`` the same fault raises
      :class:`TerrainPhysicsError`.
    * ``info["flipped"]``: ``|roll|`` or ``|pitch|`` above 60°, or the robot upside down.
    * ``info["off_terrain"]``: the robot centre within 1 m of the terrain's edge.
    * ``info["is_success"]``: the robot centre within ``goal_radius`` (0.5 m) of the goal.
    * ``info["stuck"]``: 5 s of driving commands (linear fraction > 0) moved it less than 0.2 m.

    Truncation: the scenario's ``time_limit`` (40 s = 400 steps) runs out (``info["timeout"]``).

    ## Info

    ``is_success``, ``flipped``, ``stuck``, ``off_terrain``, ``physics_fault``, ``timeout``
    (bools); ``vibration`` (V_b = Σ_{k=0}^{3} γ^k (|ω_roll,t−k| + |ω_pitch,t−k|), γ = 0.9, the
    value :func:`msviper_gym.metrics.vibration_of_states` gives for the observation);
    ``roll_rate``, ``pitch_rate`` (rad/s), ``roll``, ``pitch`` (rad); ``executed_velocity``
    (``array([v, ω])``: speed along the heading and yaw rate, measured); ``goal_distance``,
    ``path_length`` (m); ``position`` (``array([x, y, z])``); ``scenario``.

    ## Timing

    One step is 0.1 s of simulated time: four 0.025 s Bullet steps with 10 solver iterations
    (``[physics]``). The Husky then rests still (V_b about 0) and its vibration driving over the
    ``rough`` and ``washboard`` ground is within about a tenth of that with 0.0125 s steps, while
    0.05 s steps overstate it by half on ``rough`` and 0.1 s steps make the robot jitter; a step
    costs about a quarter of a millisecond of physics.

    ## Arguments

    * ``scenario`` - the scenario to start with (default ``"rough"``); switch per episode with
      ``reset(options={"scenario": name})`` (the choice sticks).
    * ``scenario_file`` - a path, a packaged file name or a
      :class:`~msviper_gym.envs.terrain.scenarios.ScenarioSet`; default ``envs/terrain.toml``.
    * ``max_episode_steps`` - optional cap on every scenario's time limit, in steps.
    * ``render_mode`` - ``None`` or ``"rgb_array"`` (a top-down heightmap with the robot, its
      path and the goal; no window).
    * ``render_size`` - side of the rendered image in pixels (default 480).

    ## Version History

    * v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": RENDER_MODES, "render_fps": 10}

    def __init__(
        self,
        scenario: str = "rough",
        *,
        scenario_file: str | Path | ScenarioSet | None = None,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        render_size: int = 480,
    ) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(unknown_name_message("render_mode", render_mode, [None, *RENDER_MODES]))
        if isinstance(render_size, bool) or not isinstance(render_size, int | np.integer) or not 16 <= render_size <= 8192:
            raise TerrainOptionsError(f"render_size must be an integer from 16 to 8192 pixels, got {short_repr(render_size)}")
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int) or max_episode_steps < 1
        ):
            raise TerrainOptionsError(f"max_episode_steps must be a positive integer or None, got {short_repr(max_episode_steps)}")
        self.scenarios: ScenarioSet = load_scenarios(scenario_file)
        self._scenario = self.scenarios.get(scenario).name
        self.action_table: ActionTable = EXPANDED_ACTIONS
        robot = self.scenarios.robot
        self._velocities = self.action_table.velocities(robot.max_linear, robot.max_angular)
        self.feature_layout: FeatureLayout = terrain_layout(self.scenarios)
        low, high = self.feature_layout.bounds()
        self._low, self._high = low.astype(np.float32), high.astype(np.float32)
        self.observation_space = spaces.Box(self._low, self._high, dtype=np.float32)
        self.action_space = spaces.Discrete(self.action_table.n)
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.render_size = int(render_size)

        self._physics = self.scenarios.physics
        self._term = self.scenarios.termination
        self._rewards = self.scenarios.rewards
        self._gammas = self._term.gamma ** np.arange(self._term.imu_history)
        self._scan_offsets = self._scan_points()
        self._i_imu = _as_slice(self.feature_layout.indices(group="imu"))
        self._i_att = _as_slice(self.feature_layout.indices(group="attitude"))
        self._i_elev = _as_slice(self.feature_layout.indices(group="elevation"))
        self._scan_xy = np.empty((len(self._scan_offsets) + 1, 2))  # the robot, then every cell
        self._driving = [bool(f > 0.0) for f in self.action_table.fractions[:, 0]]
        self._commands = [(float(v), float(w)) for v, w in self._velocities]  # (m/s, rad/s) per action
        self._flip_cos = math.cos(math.radians(self._term.flip_angle_deg))
        self._flip = math.radians(self._term.flip_angle_deg)
        self._stuck_window = max(1, round(self._term.stuck_time / self._physics.control_dt))

        self.world = HuskyWorld(robot, self._physics)
        self.heightfield: Heightfield | None = None
        self.goal = np.zeros(2)
        self.path: list[NDArray[np.float64]] = []
        self._obs = np.zeros(len(self.feature_layout), dtype=np.float32)
        self._rates = np.zeros((self._term.imu_history, 2))
        self._started = False
        self._broken = False

    # ------------------------------------------------------------------ properties
    @property
    def dt(self) -> float:
        """Simulated seconds per step (the control period)."""
        return float(self._physics.control_dt)

    @property
    def scenario(self) -> str:
        """The scenario of the current (or next) episode."""
        return self._scenario

    def _max_steps(self) -> int:
        steps = self._scenario_steps  # the episode's scenario's time limit in steps (reset)
        return steps if self.max_episode_steps is None else min(steps, self.max_episode_steps)

    # ------------------------------------------------------------------ sensing
    def _scan_points(self) -> NDArray[np.float64]:
        """``(cells, 2)`` robot-frame (forward, left) centres of the elevation cells, in layout order."""
        cells = [f for f in self.feature_layout if f.group == "elevation"]
        r = np.array([0.5 * (f.r_min + f.r_max) for f in cells])
        a = np.array([0.5 * (f.angle_min + f.angle_max) for f in cells])
        return np.column_stack([r * np.cos(a), r * np.sin(a)])

    def _elevation(self, state: HuskyState) -> NDArray[np.float64]:
        cos, sin = math.cos(state.yaw), math.sin(state.yaw)
        rot = np.array([[cos, -sin], [sin, cos]])
        points, xy = self._scan_xy, state.position[:2]
        points[0] = xy
        np.add(xy, self._scan_offsets @ rot.T, out=points[1:])
        z = state.position[2]
        scan = self.scenarios.height_scan
        h = self.world.ray_heights(points, z + scan.ray_height, z - scan.ray_height)
        limit = scan.max_abs
        base = h[0] if np.isfinite(h[0]) else z
        rel = np.where(np.isfinite(h[1:]), h[1:] - base, -limit)
        return np.clip(rel, -limit, limit)

    def _goal_polar(self, state: HuskyState) -> tuple[float, float]:
        dx, dy = self.goal - state.position[:2]
        return math.hypot(dx, dy), _wrap(math.atan2(dy, dx) - state.yaw)

    def _observe(self, state: HuskyState, distance: float, angle: float, prev_action: int) -> NDArray[np.float32]:
        obs = np.empty(len(self.feature_layout), dtype=np.float32)
        obs[0], obs[1], obs[2] = distance, angle, prev_action
        obs[self._i_imu] = self._rates.ravel()
        obs[self._i_att] = (state.roll, state.pitch)
        obs[self._i_elev] = self._elevation(state)
        return np.clip(obs, self._low, self._high, out=obs)

    def _vibration(self) -> float:
        return float(np.abs(self._rates).sum(axis=1) @ self._gammas)

    def _fault(self, state: HuskyState) -> bool:
        if not state.is_finite():
            return True
        v = state.linear_velocity
        if math.sqrt(float(v.dot(v))) > self._physics.max_speed:  # np.linalg.norm's own sum
            return True
        return max(abs(w) for w in state.body_rates.tolist()) > self._physics.max_rate

    # ------------------------------------------------------------------ the API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start an episode: draw a terrain and a goal of the current scenario, place the robot."""
        super().reset(seed=seed)
        opts = check_options(options, _RESET_OPTIONS, example="{'scenario': 'bumps'}", error=TerrainOptionsError)
        if opts.get("scenario") is not None:
            self._scenario = self.scenarios.get(opts["scenario"]).name
        if self._broken:  # NaN may poison Bullet's broadphase: start from a fresh client
            self.world.close()
            self.world = HuskyWorld(self.scenarios.robot, self._physics)
            self._broken = False
        scenario = self.scenarios.get(self._scenario)
        self._goal_radius = scenario.goal_radius
        self._scenario_steps = scenario.max_steps(self.dt)
        rng = self.np_random
        self.heightfield = sample_heightfield(scenario, rng)
        self.goal = np.array(sample_goal(scenario, rng))
        heading = math.atan2(self.goal[1], self.goal[0]) + float(rng.uniform(-scenario.heading_noise, scenario.heading_noise))
        self.world.set_terrain(self.heightfield)
        self.world.place_robot(0.0, 0.0, _wrap(heading))
        state = self.world.state()
        if self._fault(state):
            raise TerrainPhysicsError(
                f"the physics broke while placing the robot (scenario {self._scenario!r}, position "
                f"{state.position.tolist()}); check [physics] and [robot] in {self.scenarios.source}"
            )
        self._rates[:] = 0.0
        self._rates[0] = state.body_rates[:2]
        distance, angle = self._goal_polar(state)
        self._obs = self._observe(state, distance, angle, STOP_ACTION)
        self._distance = distance
        self._steps = 0
        self._path_length = 0.0
        self._last_state = state
        self.path = [state.position.copy()]
        # the positions of the last stuck_window steps and the one before them, and how many
        # steps in a row (up to now) drove forward
        self._window: deque[NDArray[np.float64]] = deque(maxlen=self._stuck_window + 1)
        self._window.append(state.position[:2].copy())
        self._driving_run = 0
        self._started = True
        return self._obs.copy(), self._info(state, np.zeros(2), distance)

    def _info(
        self, state: HuskyState, executed: NDArray[np.float64], distance: float,
        vibration: float | None = None, **flags: bool,
    ) -> dict[str, Any]:
        info = {
            "is_success": False, "flipped": False, "stuck": False, "off_terrain": False,
            "physics_fault": False, "timeout": False,
        }
        info.update(flags)
        info.update(
            vibration=self._vibration() if vibration is None else vibration,
            roll_rate=float(self._rates[0, 0]),
            pitch_rate=float(self._rates[0, 1]),
            roll=float(state.roll),
            pitch=float(state.pitch),
            executed_velocity=executed,
            goal_distance=float(distance),
            path_length=float(self._path_length),
            position=state.position.copy(),
            scenario=self._scenario,
        )
        return info

    def step(self, action: Any) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        """Execute one motion primitive for ``dt`` (0.1 s) of physics."""
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = _check_action(action, self.action_table.n)
        linear, angular = self._commands[a]
        self.world.drive(linear, angular)
        self.world.step(self._physics.substeps)
        state = self.world.state()
        self._steps += 1
        if self._fault(state):
            self._started = False
            self._broken = True
            gym.logger.warn(
                f"TerrainEnv: the physics broke at step {self._steps} (NaN or a speed beyond "
                f"[physics] limits); the episode ends with info['physics_fault']"
            )
            prev = self._last_state
            return self._obs.copy(), float(self._rewards.physics_fault), True, False, self._info(
                prev, np.zeros(2), self._distance, physics_fault=True
            )
        self._rates[1:] = self._rates[:-1].copy()
        self._rates[0] = state.body_rates[:2]
        distance, angle = self._goal_polar(state)
        moved = state.position[:2] - self._last_state.position[:2]
        self._path_length += math.sqrt(float(moved.dot(moved)))  # np.linalg.norm's own sum
        self.path.append(state.position.copy())
        self._window.append(state.position[:2].copy())
        self._driving_run = self._driving_run + 1 if self._driving[a] else 0
        self._obs = self._observe(state, distance, angle, a)
        r = self._rewards
        vibration = self._vibration()
        reward = r.progress * (self._distance - distance) + r.step - r.vibration * vibration
        half = self.heightfield.half_size if self.heightfield is not None else math.inf
        flags: dict[str, bool] = {}
        if abs(state.roll) > self._flip or abs(state.pitch) > self._flip or state.up_z < self._flip_cos:
            flags["flipped"], reward = True, reward + r.flipped
        elif max(abs(state.position[0]), abs(state.position[1])) > half - self._term.border:
            flags["off_terrain"], reward = True, reward + r.off_terrain
        elif distance <= self._goal_radius:
            flags["is_success"], reward = True, reward + r.goal
        elif self._is_stuck():
            flags["stuck"], reward = True, reward + r.stuck
        terminated = bool(flags)
        truncated = not terminated and self._steps >= self._max_steps()
        if truncated:
            flags["timeout"] = True
        self._distance = distance
        self._last_state = state
        executed = np.array([state.forward_speed, state.body_rates[2]])
        info = self._info(state, executed, distance, vibration, **flags)
        return self._obs.copy(), float(reward), terminated, truncated, info

    def _is_stuck(self) -> bool:
        """The last ``stuck_window`` steps all drove forward and moved the robot less than
        ``stuck_distance``."""
        window = self._window
        if len(window) <= self._stuck_window or self._driving_run < self._stuck_window:
            return False
        return float(np.linalg.norm(window[-1] - window[0])) < self._term.stuck_distance

    def world_snapshot(self) -> dict[str, Any] | None:
        """Where things are now, for pictures of an episode (what the evaluation runner records
        with ``record=("positions",)``): the robot's pose ``robot`` (x, y, yaw), the ``goal``,
        ``frame_extent`` (the terrain square, which the ``rgb_array`` frame shows edge to edge)
        and, right after a reset, the terrain's ``heights`` (``[iy, ix]``, y up, spanning that
        square); ``None`` before the first reset."""
        if self.heightfield is None:
            return None
        state = self._last_state
        half = self.heightfield.half_size
        snap: dict[str, Any] = {
            "robot": np.array([state.position[0], state.position[1], state.yaw], dtype=np.float64),
            "peds": None, "goal": self.goal.copy(), "room": None,
            "frame_extent": (-half, half, -half, half),
        }
        if self._steps == 0:
            snap["heights"] = np.asarray(self.heightfield.heights, dtype=np.float64)
        return snap

    def render(self) -> NDArray[np.uint8] | None:
        """A top-down RGB picture of the heightmap with the robot, its path and the goal."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' to "
                "TerrainEnv (or gym.make)."
            )
            return None
        from msviper_gym.envs.terrain.render import render_frame

        return render_frame(self, self.render_size)

    def close(self) -> None:
        """Release the pybullet client (idempotent); the env cannot be used afterwards."""
        world = getattr(self, "world", None)
        if world is not None:
            world.close()
