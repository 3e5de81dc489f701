"""``IndoorEnv``: a differential-drive robot among static obstacles and walking pedestrians."""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

from msviper_gym.actions import ActionTable
from msviper_gym.envs._navigation import RENDER_MODES, NavigationEnv, check_render_mode
from msviper_gym.envs._options import (
    InvalidOptionsError,
    RenderSizeError,
    check_options,
    check_render_size,
)
from msviper_gym.envs.indoor.scenarios import ScenarioSet, load_scenarios
from msviper_gym.envs.indoor.sim import IndoorSimulation
from msviper_gym.envs.indoor.world import WorldLayout
from msviper_gym.errors import UnknownOptionError
from msviper_gym.sensors import LidarSpec

# The option checks are shared by the families (``msviper_gym.envs._options``); they stay
# importable from here.
__all__ = [
    "RENDER_MODES",
    "IndoorEnv",
    "InvalidOptionsError",
    "RenderSizeError",
    "UnknownOptionError",
    "check_options",
    "check_render_size",
]

_RESET_OPTIONS = ("scenario", "layout")


class IndoorEnv(NavigationEnv):
    """Indoor obstacle avoidance: reach a goal among obstacles and pedestrians.

    ## Description

    A differential-drive robot (a disc of radius 0.2 m, at most 0.5 m/s and 1.5 rad/s) starts
    somewhere in a walled room and must reach a goal point without touching a wall, a static
    obstacle (boxes, pillars) or a pedestrian. Pedestrians follow a social-force model: walkers
    loop through their own waypoints at their own preferred speed, standing people hold their
    spot and step aside; all keep away from each other, from obstacles and from the robot. The
    robot senses the world with a planar lidar (512 beams over ±120°, 4 m). This is the paper's
    "Indoor Obstacle Avoidance" environment; its scenarios (stages of the curriculum and stress
    tests) live in ``envs/indoor.toml``:

    | scenario      | world                                                                 |
    |---------------|-----------------------------------------------------------------------|
    | ``empty``       | an empty 8 × 8 m room (learn to reach the goal)                       |
    | ``static``      | 3–5 boxes and 3–5 pillars, half of them near the direct path          |
    | ``pedestrians`` | 10 walkers plus 2 boxes and 2 pillars (the benchmark scenario)        |
    | ``crowd``       | 14–18 walkers and 4–6 standing people in a 12 × 12 m room             |
    | ``blockade``    | a row of standing people across the direct path, gaps at its ends     |
    | ``doorway``     | a dividing wall with one 0.7–1.0 m opening or a short corridor        |

    The curriculum order is ``empty → static → pedestrians → crowd``
    (``env.unwrapped.scenarios.curriculum``); ``blockade`` and ``doorway`` provoke freezing and
    oscillation, the behaviours that MSVIPER's tree modifications fix.

    ## Action Space

    ``Discrete(15)`` (``action_set="expanded"``, the default) or ``Discrete(6)``
    (``action_set="standard"``): the motion primitives of :mod:`msviper_gym.actions`, each a
    (linear, angular) pair of fractions of the maximum speeds. Ids 0–5 are the standard set
    (0 forward+right, 1 turn right, 2 forward, 3 stop, 4 forward+left, 5 turn left), so a policy
    trained on the standard set runs unchanged on the expanded one. The expanded set is the
    default because tree modifications assign its reduced-speed actions (ids 6–14).

    ## Observation Space

    A ``Dict``:

    * ``"scan"``: ``Box(0, 4, (512,), float32)``, lidar ranges in metres, beam 0 rightmost
      (:class:`~msviper_gym.sensors.LidarSpec`, ``env.unwrapped.lidar_spec``); no hit reads 4.
    * ``"goal"``: ``Box([0, -π], [d_max, π], (2,), float32)``, the goal's distance (m) and
      angle (rad, positive = to the left) in the robot frame; ``d_max`` is the largest room
      diagonal of the scenario file.
    * ``"prev_action"``: ``Discrete(n_actions)``, the previous action (3 = stop after a reset).

    ``msviper_gym.envs.indoor.make_indoor_env`` (the registered entry point) wraps this in
    :class:`~msviper_gym.wrappers.NavigationFeatureObservation`, the paper's 213-dim state.

    ## Rewards

    From ``[rewards]`` of the scenario file: +20 on reaching the goal, −20 on a collision
    (collision wins when both happen in one step), otherwise ``0.2 × (d_prev − d)``, the metres
    gained toward the goal this step (plus ``step``, 0 by default).

    ## Starting State

    A world is drawn from the scenario by :func:`~msviper_gym.envs.indoor.generator.sample_layout`
    using the env's ``np_random``: start and goal ``goal_distance`` apart and clear of
    obstacles, the robot's heading the bearing to the goal plus ``U(−h, h)`` (``heading_noise``;
    uniform for most scenarios), the robot at rest, no pedestrian within 1 m of it.

    ## Episode End

    * Termination: the robot centre comes within ``goal_radius`` (0.3 m) of the goal
      (``info["is_success"]``), or the robot disc overlaps a wall, obstacle or pedestrian
      (``info["collision"]``). Collision is geometric overlap with the 0.2 m disc (the authors'
      env thresholds the scan at 0.22 m instead).
    * Truncation: the scenario's ``time_limit`` (e.g. 60 s = 600 steps) runs out
      (``info["timeout"]``). The env truncates by itself, per scenario; the registered
      ``max_episode_steps`` is the longest scenario limit, so Gymnasium's ``TimeLimit`` is only
      a backstop (it fires first only when a user asks ``gym.make`` for a shorter horizon).

    ## Info

    ``is_success``, ``collision``, ``timeout`` (bools); ``path_length`` (m travelled this
    episode); ``min_ped_distance`` (m between the robot's and the nearest pedestrian's surfaces
    at this step, negative when they overlap, ``inf`` without pedestrians); ``goal_distance`` (m); ``executed_velocity``
    (``array([v, ω])`` executed this step); ``stopped`` (``|v|`` below ``stop_threshold``,
    0.05 m/s; turning on the spot counts as stopped); ``scenario`` (name).

    ## Arguments

    * ``scenario`` - the scenario to start with (default ``"pedestrians"``); switch per episode
      with ``reset(options={"scenario": name})`` (the choice sticks for later resets).
    * ``action_set`` - ``"expanded"`` (default) or ``"standard"``.
    * ``scenario_file`` - a path, a packaged file name, or a
      :class:`~msviper_gym.envs.indoor.scenarios.ScenarioSet` (scenarios are injected, not
      subclassed); default the packaged ``envs/indoor.toml``.
    * ``lidar`` - a :class:`~msviper_gym.sensors.LidarSpec` to override the file's geometry.
    * ``lidar_noise_std``, ``lidar_dropout`` - Gaussian range noise (m) and the probability that
      a beam is dropped (reads ``max_range``); default the file's (0 and 0).
    * ``max_episode_steps`` - optional cap on every scenario's time limit, in steps.
    * ``render_mode`` - ``None``, ``"rgb_array"`` or ``"human"`` (a pygame window).
    * ``render_size`` - side of the rendered image in pixels (default 480).
    * ``render_beams`` / ``render_grid`` - draw lidar beams / an occupancy-grid overlay.

    ``reset(options=...)`` accepts ``scenario`` and ``layout`` (a
    :class:`~msviper_gym.envs.indoor.world.WorldLayout` to run instead of a random world).

    ## Version History

    * v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": RENDER_MODES, "render_fps": 10}

    def __init__(
        self,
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
        check_render_mode(render_mode)
        self.scenarios: ScenarioSet = load_scenarios(scenario_file)
        self.sim = IndoorSimulation(
            1,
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
        self.observation_space = self.sim.observation_space()
        self.action_space = spaces.Discrete(self.action_table.n)
        self.render_mode = render_mode
        self._render_options = {
            "size": check_render_size(render_size), "beams": render_beams, "grid": render_grid
        }
        self._viewer: Any = None
        self._action = np.zeros(1, dtype=np.int64)
        self._rngs: list[np.random.Generator] = []
        self._started = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Start an episode: draw a world of the current scenario (see the class docstring)."""
        super().reset(seed=seed)
        opts = check_options(options, _RESET_OPTIONS)
        if opts.get("scenario") is not None:
            self.sim.set_scenario(0, opts["scenario"])
        layout = opts.get("layout")
        if layout is not None and not isinstance(layout, WorldLayout):
            raise TypeError(f"options['layout'] must be a WorldLayout, got {type(layout).__name__}")
        self._rngs = [self.np_random]
        self.sim.reset([0], self._rngs, [layout])
        self._started = True
        if self.render_mode == "human":
            self.render()
        return self._obs(), self.sim.info(0)

    def _advance(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.sim.step(self._action, self._rngs)

    def _render_frame(self) -> np.ndarray:
        from msviper_gym.envs.indoor.render import render_frame

        return render_frame(self.sim, 0, **self._render_options)
