"""``FindFollowEnv``: leave a room, find a person walking through a warehouse, follow them."""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

from msviper_gym.actions import ActionTable
from msviper_gym.envs._navigation import RENDER_MODES, NavigationEnv, check_render_mode
from msviper_gym.envs._options import check_options, check_render_size
from msviper_gym.envs.findfollow.generator import WarehouseLayout
from msviper_gym.envs.findfollow.scenarios import ScenarioSet, load_scenarios
from msviper_gym.envs.findfollow.sim import FindFollowSimulation
from msviper_gym.sensors import LidarSpec

__all__ = ["FindFollowEnv"]

_RESET_OPTIONS = ("scenario", "layout")


class FindFollowEnv(NavigationEnv):
    """Find and follow: leave the start room, find a walking person, follow them.

    ## Description

    The robot of ``MSViper/Indoor-v0`` (a differential-drive disc of radius 0.2 m, at most
    0.5 m/s and 1.5 rad/s, the same 512-beam lidar over ±120° and 4 m) starts in one room of a
    procedurally generated warehouse: a grid of rooms (2 × 3 by default, 16 × 12 m) joined by
    doors, aisles of shelves and randomly rotated boxes, every layout connected (a flood fill
    at the robot's clearance reaches every door and the person's route). A person walks a loop
    of waypoints through several rooms with the indoor env's social-force model: they avoid
    walls, shelves, boxes and other walkers (``workers``), step away from the robot, and pause
    now and then. The robot carries a target detector: the person is in view when within
    ``target.range`` (6 m), within ``± target.fov_deg / 2`` (± 60°) of the heading and not
    occluded by a wall, shelf or box (one ray of the lidar's own ray cast). This is the paper's
    second environment; its three stages are the scenarios of ``envs/findfollow.toml``:

    | scenario | stage                                                                       |
    |----------|-----------------------------------------------------------------------------|
    | ``exit``   | leave the start room through a door (the goal is its nearest door)         |
    | ``find``   | leave the start room and get the person in view within ``find_range`` (3 m) |
    | ``follow`` | start behind the person and follow them: in view, in the band, not ahead    |

    The curriculum is ``exit → find → follow`` (``env.unwrapped.scenarios.curriculum``) with
    the training budgets of ``[curriculum] timesteps``.

    ## Action Space

    As ``MSViper/Indoor-v0``: ``Discrete(15)`` (``action_set="expanded"``, the default) or
    ``Discrete(6)`` (``"standard"``), the motion primitives of :mod:`msviper_gym.actions`.

    ## Observation Space

    As ``MSViper/Indoor-v0``, a ``Dict`` of ``"scan"`` (``Box(0, 4, (512,), float32)``),
    ``"goal"`` (``Box([0, -π], [d_max, π], (2,), float32)``, distance and angle of the goal in
    the robot frame, ``d_max`` the warehouse diagonal) and ``"prev_action"``; the registered
    entry point wraps it in :class:`~msviper_gym.wrappers.NavigationFeatureObservation`, the
    same 213 features and feature layout (grid lags 0–2, goal distance and angle, previous
    action). The goal is chosen by this rule, first match wins (``info["goal_source"]``):

    1. ``"seen"``: the person is in view - the goal is the person's position;
    2. ``"last_seen"``: they were seen within the last ``target.memory`` (3 s) - where they
       were last seen (the memory ages out after that);
    3. ``"exit"``: the robot has not left its start room - a point ``exit_depth + 0.1`` m
       beyond the room's door nearest to the robot's start;
    4. ``"route"``: otherwise, the waypoint the person is walking to (their known round).

    The ``exit`` stage always uses ``"exit"``; the ``follow`` stage never does.

    ## Rewards

    From each scenario's ``rewards`` table. Every stage: ``collision`` (−20) on a collision,
    which ends the episode and replaces any other reward; ``step`` (0) every other step;
    ``progress`` (0.2) × metres gained toward the goal, counted only while the goal keeps its
    source (a switch of source is not progress).

    * ``exit``: ``success`` (+20) on leaving the start room (the robot centre ``exit_depth``,
      0.4 m, beyond its walls), otherwise the progress toward the exit point.
    * ``find``: ``success`` (+20) when the person is in view within ``find_range`` (3 m);
      ``exit_bonus`` (+5) once, on leaving the start room; otherwise the progress.
    * ``follow``: ``follow`` (+0.5) each step spent following (in view, centre distance in
      ``band`` = [0.8, 2.0] m, and not within ``ahead_angle_deg`` = 60° of a walking person's
      direction); ``too_close`` (−0.2) each step in view but nearer than the band; otherwise
      the progress toward the band (metres gained on ``max(0, distance − band[1])``);
      ``lost`` (−10) when the person has been out of view for ``lose_time`` (10 s).

    ## Starting State

    A warehouse is drawn by :func:`~msviper_gym.envs.findfollow.generator.sample_layout`
    from the env's ``np_random`` (seeded, reproducible). ``exit`` and ``find``: the robot at
    rest in its start room (no shelves there), any heading; the person starts in another room.
    ``follow``: the person somewhere on their route, the robot ``start_gap`` (1.2–1.8 m) behind
    them along it, facing them, with a clear line of sight. The person's pauses are drawn at
    reset too.

    ## Episode End

    * Termination: a collision (the robot disc overlaps a wall, shelf, box, the person or a
      worker; ``info["collision"]``) in every stage; ``exit``: leaving the start room;
      ``find``: finding the person; ``follow``: losing them for ``lose_time``
      (``info["lost"]``).
    * Truncation: the scenario's ``time_limit`` (exit 40 s, find 90 s, follow 60 s; 10 steps
      per second) runs out (``info["timeout"]``); the registered ``max_episode_steps`` is the
      longest limit, a backstop.
    * Success (``info["is_success"]``): ``exit`` and ``find`` on the terminating step as
      above; ``follow`` on the truncating step when the episode's following share reached
      ``success_share`` (0.7).

    ## Info

    ``is_success``, ``collision``, ``timeout``, ``lost`` (bools); ``target_visible`` (the
    detector sees the person), ``target_distance`` (m, robot centre to person centre, seen or
    not), ``following`` (this step), ``following_share`` (the share of this episode's steps
    spent following), ``goal_source`` (``"seen"``, ``"last_seen"``, ``"exit"``, ``"route"``),
    ``goal_distance`` (m), ``exited`` (the robot has left its start room); and, as
    ``Indoor-v0``, ``path_length``, ``min_ped_distance``, ``executed_velocity``, ``stopped``,
    ``scenario``.

    ## Arguments

    * ``scenario`` - the stage to start with (default ``"follow"``); switch per episode with
      ``reset(options={"scenario": name})`` (the choice sticks for later resets).
    * ``action_set`` - ``"expanded"`` (default) or ``"standard"``.
    * ``scenario_file`` - a path, a packaged file name or a
      :class:`~msviper_gym.envs.findfollow.scenarios.ScenarioSet`; default the packaged
      ``envs/findfollow.toml``.
    * ``max_episode_steps`` - optional cap on every scenario's time limit, in steps.
    * ``render_mode`` - ``None``, ``"rgb_array"`` or ``"human"`` (a pygame window).
    * ``render_size`` - side of the rendered image in pixels (default 480).
    * ``render_beams`` - draw the lidar beams (default False; the view cone is always drawn).

    ``reset(options=...)`` accepts ``scenario`` and ``layout`` (a
    :class:`~msviper_gym.envs.findfollow.generator.WarehouseLayout` to run instead of a random
    warehouse).

    ## Version History

    * v0: initial version.
    """

    #: ``episode_info_keys``: the info entries that measure the whole episode so far (the
    #: evaluation runner keeps their last value per episode and their mean).
    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": RENDER_MODES,
        "render_fps": 10,
        "episode_info_keys": ("following_share",),
    }

    def __init__(
        self,
        scenario: str = "follow",
        *,
        action_set: str = "expanded",
        scenario_file: str | Path | ScenarioSet | None = None,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        render_size: int = 480,
        render_beams: bool = False,
    ) -> None:
        check_render_mode(render_mode)
        self.scenarios: ScenarioSet = load_scenarios(scenario_file)
        self.sim = FindFollowSimulation(
            1, self.scenarios, scenario, action_set=action_set, max_episode_steps=max_episode_steps
        )
        self.lidar_spec: LidarSpec = self.sim.lidar_spec
        self.action_table: ActionTable = self.sim.action_table
        self.robot = self.scenarios.robot
        self.observation_space = self.sim.observation_space()
        self.action_space = spaces.Discrete(self.action_table.n)
        self.render_mode = render_mode
        self._render_options = {"size": check_render_size(render_size), "beams": render_beams}
        self._viewer: Any = None
        self._action = np.zeros(1, dtype=np.int64)
        self._started = False

    @property
    def layout(self) -> WarehouseLayout | None:
        """The warehouse of the current episode (rooms, doors; its world as drawn at reset)."""
        return self.sim.layouts[0]

    def world_snapshot(self) -> dict[str, Any]:
        """Where things are now, for pictures of an episode (what the evaluation runner records
        with ``record=("positions",)``): the robot's pose ``robot`` (x, y, heading), every
        walker's position ``peds`` (the person is pedestrian ``target`` = 0, the others are
        workers), the current ``goal`` and the warehouse's extent ``room`` (width, height)."""
        w = self.world
        return {"robot": np.array(w.robot, dtype=np.float64), "peds": np.array(w.ped_pos, dtype=np.float64),
                "goal": np.array(w.goal, dtype=np.float64), "room": (float(w.room[0]), float(w.room[1])),
                "target": 0}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Start an episode: draw a warehouse of the current stage (see the class docstring)."""
        super().reset(seed=seed)
        opts = check_options(options, _RESET_OPTIONS)
        if opts.get("scenario") is not None:
            self.sim.set_scenario(0, opts["scenario"])
        layout = opts.get("layout")
        if layout is not None and not isinstance(layout, WarehouseLayout):
            raise TypeError(
                f"options['layout'] must be a WarehouseLayout, got {type(layout).__name__}"
            )
        self.sim.reset([0], [self.np_random], [layout])
        self._started = True
        if self.render_mode == "human":
            self.render()
        return self._obs(), self.sim.info(0)

    def _advance(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.sim.step(self._action)

    def _render_frame(self) -> np.ndarray:
        from msviper_gym.envs.findfollow.render import render_frame

        return render_frame(self.sim, 0, **self._render_options)
