"""The batched find-and-follow simulation, shared by the single and the vector env.

:class:`FindFollowSimulation` runs ``N`` warehouses on the indoor env's kernels - the
struct-of-arrays :class:`~msviper_gym.envs.indoor.world.WorldBatch` and its step kernel (the
robot's arc motion, the social-force crowd of :mod:`msviper_gym.envs.indoor.crowd`, collision
and the exact lidar of :mod:`msviper_gym.envs.indoor.lidar`) - and adds, in the kernel
:func:`_advance` (run with the world step in one numba call per step, :func:`_step_batch`),
what this task needs on top:

* the **target detector**: the person (pedestrian 0) is in view when within ``target.range``,
  within ``± fov_deg / 2`` of the heading and not occluded; occlusion is one ray of the lidar's
  own ray cast (:func:`~msviper_gym.envs.indoor.lidar.cast_ray`) from the robot towards the person,
  against the walls, shelves and boxes (other people do not occlude);
* the **goal rule** (the goal features of the 213-dim state), in this order: the person's
  position when in view (``"seen"``); the last position where they were seen, for ``memory``
  seconds (``"last_seen"``); the exit point beyond the start room's nearest door while the
  robot has not yet left that room (``"exit"``); otherwise the waypoint the person is walking
  to (``"route"``, the person's known round). The exit stage always uses ``"exit"``;
* **following**: in view, ``band[0] <= distance <= band[1]`` (centre to centre) and not ahead
  of them (ahead = within ``ahead_angle_deg`` of a walking person's direction);
* the person's **pauses**, drawn at reset (exponential gaps of mean ``pause_interval``,
  lengths ``pause_duration``): a pausing person becomes a standing pedestrian of the crowd
  kernel that holds its spot (and still steps aside for the robot), then walks on;
* per-stage **rewards** and **episode ends** (see :class:`~.env.FindFollowEnv`).

Everything per world is a row of a few arrays, and every world carries its stage's constants,
so a batch may mix stages and the single env (a batch of one) reproduces the vector env's rows
bit for bit.

The kernels are cached on disk (``cache=True``), and numba checks only a cached kernel's own
source file: after editing ``lidar.py``, ``crowd.py`` or ``world.py`` of
``msviper_gym/envs/indoor/`` in place, delete ``msviper_gym/envs/findfollow/__pycache__/*.nb[ic]``
too, so that :func:`_advance` (which calls the ray cast) and :func:`_step_batch` (which calls
the world kernel) are rebuilt.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from numba import njit
from numpy.typing import NDArray

from msviper_gym.actions import STOP_ACTION, ActionTable, action_table
from msviper_gym.envs.findfollow.generator import WarehouseLayout, sample_layout
from msviper_gym.envs.findfollow.scenarios import Scenario, ScenarioError, ScenarioSet
from msviper_gym.envs.indoor.lidar import beam_tables, cast_ray
from msviper_gym.envs.indoor.sim import InvalidActionError, raw_observation_space
from msviper_gym.envs.indoor.world import WorldBatch, step_worlds
from msviper_gym.sensors import LidarSpec

__all__ = ["GOAL_SOURCES", "FindFollowSimulation"]

#: Names of the goal sources, by the code the kernel writes (``info["goal_source"]``).
GOAL_SOURCES = ("seen", "last_seen", "exit", "route")
_SEEN, _LAST_SEEN, _EXIT, _ROUTE = range(4)
_SOURCE_NAMES = np.array(GOAL_SOURCES, dtype=object)
_EXIT_STAGE, _FIND_STAGE, _FOLLOW_STAGE = range(3)
_MAX_PAUSES = 32
_NEVER = 10**9  # the steps out of view of a person not yet seen

# float state columns
(F_PREV_DIST, F_PATH, F_LAST_X, F_LAST_Y, F_TDIST, F_TANGLE, F_GOAL_X, F_GOAL_Y,
 F_GOAL_DIST, F_SAVED_X, F_SAVED_Y, F_SAVED_SPEED, F_ROOM_X0, F_ROOM_Y0, F_ROOM_X1, F_ROOM_Y1,
 F_EXIT_X, F_EXIT_Y, N_F) = range(19)
# int state columns
(I_STEPS, I_MAX_STEPS, I_STAGE, I_SOURCE, I_PREV_SOURCE, I_FOLLOW_STEPS, I_EVER_SEEN,
 I_EXITED, I_VISIBLE, I_FOLLOWING, I_SUCCESS, I_TIMEOUT, I_LOST, I_PAUSED, I_PAUSE_K,
 I_N_PAUSES, I_SAVED_K, I_UNSEEN, N_I) = range(19)
# per-world constants
(C_SUCCESS, C_COLLISION, C_PROGRESS, C_STEP, C_EXIT_BONUS, C_FOLLOW, C_TOO_CLOSE, C_LOST,
 C_BAND_LO, C_BAND_HI, C_COS_AHEAD, C_FIND_RANGE, C_SUCCESS_SHARE, C_LOSE_TIME, C_EXIT_DEPTH,
 C_RANGE, C_HALF_FOV, C_MEMORY, C_DT, C_MAX_GOAL, C_WALKING, N_C) = range(22)

_PI = math.pi
_TWO_PI = 2.0 * math.pi


@njit(cache=True)
def _advance(
    mask: NDArray[np.bool_], resetting: bool, actions: NDArray[np.int64],
    pose: NDArray[np.float64], velocity: NDArray[np.float64], collided: NDArray[np.bool_],
    segs: NDArray[np.float64], n_segs: NDArray[np.int64], circles: NDArray[np.float64],
    n_circles: NDArray[np.int64], ped_pos: NDArray[np.float64], ped_vel: NDArray[np.float64],
    ped_radius: NDArray[np.float64], ped_speed: NDArray[np.float64],
    ped_wp: NDArray[np.float64], ped_wp_index: NDArray[np.int64],
    consts: NDArray[np.float64], fs: NDArray[np.float64], ints: NDArray[np.int64],
    pauses: NDArray[np.int64], prev_action: NDArray[np.int64], scan64: NDArray[np.float64],
    scan32: NDArray[np.float32], goal_obs: NDArray[np.float32], reward: NDArray[np.float64],
    terminated: NDArray[np.bool_], truncated: NDArray[np.bool_], world_goal: NDArray[np.float64],
) -> None:
    """Detector, goal rule, following, rewards, episode ends and pauses of the ``mask`` rows.

    Called after each physics step, and with ``resetting`` after a reset (then only the
    observation side runs: no step is counted, no reward, no pause). The chosen goal is also
    written to the world batch's ``world_goal`` rows (what the world kernel senses next).
    """
    for b in range(mask.shape[0]):
        if not mask[b]:
            if not resetting:  # a reset leaves the other rows' step results alone
                reward[b] = 0.0
                terminated[b] = False
                truncated[b] = False
            continue
        c = consts[b]
        dt = c[C_DT]
        stage = ints[b, I_STAGE]
        if not resetting:
            ints[b, I_STEPS] += 1
            fs[b, F_PATH] += abs(velocity[b, 0]) * dt
        px = pose[b, 0]
        py = pose[b, 1]
        qx = ped_pos[b, 0, 0]
        qy = ped_pos[b, 0, 1]
        qr = ped_radius[b, 0]
        dx = qx - px
        dy = qy - py
        d = math.sqrt(dx * dx + dy * dy)
        ang = math.atan2(dy, dx) - pose[b, 2]
        if ang > _PI:
            ang -= _TWO_PI
        elif ang < -_PI:
            ang += _TWO_PI
        visible = False
        if d <= c[C_RANGE] and abs(ang) <= c[C_HALF_FOV]:
            if d <= qr:
                visible = True
            else:
                # one ray of the lidar from the robot towards the person; only segments whose
                # bounding box meets the sight line's can occlude
                seen = cast_ray(px, py, pose[b, 2] + ang, d, segs[b], n_segs[b], circles[b],
                                n_circles[b], min(px, qx) - 1e-6, min(py, qy) - 1e-6,
                                max(px, qx) + 1e-6, max(py, qy) + 1e-6)
                visible = seen >= d - qr
        fs[b, F_TDIST] = d
        fs[b, F_TANGLE] = ang
        if visible:
            fs[b, F_LAST_X] = qx
            fs[b, F_LAST_Y] = qy
            ints[b, I_UNSEEN] = 0
            ints[b, I_EVER_SEEN] = 1
        elif not resetting:
            ints[b, I_UNSEEN] += 1
        e = c[C_EXIT_DEPTH]
        outside = (px < fs[b, F_ROOM_X0] - e or px > fs[b, F_ROOM_X1] + e
                   or py < fs[b, F_ROOM_Y0] - e or py > fs[b, F_ROOM_Y1] + e)
        newly_exited = outside and ints[b, I_EXITED] == 0
        if outside:
            ints[b, I_EXITED] = 1

        # the goal rule
        if stage == _EXIT_STAGE:
            src = _EXIT
            gx = fs[b, F_EXIT_X]
            gy = fs[b, F_EXIT_Y]
        elif visible:
            src = _SEEN
            gx = qx
            gy = qy
        elif ints[b, I_EVER_SEEN] == 1 and ints[b, I_UNSEEN] <= c[C_MEMORY]:
            src = _LAST_SEEN
            gx = fs[b, F_LAST_X]
            gy = fs[b, F_LAST_Y]
        elif ints[b, I_EXITED] == 0:
            src = _EXIT
            gx = fs[b, F_EXIT_X]
            gy = fs[b, F_EXIT_Y]
        else:
            src = _ROUTE
            if ints[b, I_PAUSED] == 1:
                gx = fs[b, F_SAVED_X]
                gy = fs[b, F_SAVED_Y]
            else:
                k = ped_wp_index[b, 0]
                gx = ped_wp[b, 0, k, 0]
                gy = ped_wp[b, 0, k, 1]
        gdx = gx - px
        gdy = gy - py
        gd = math.sqrt(gdx * gdx + gdy * gdy)
        ga = math.atan2(gdy, gdx) - pose[b, 2]
        if ga > _PI:
            ga -= _TWO_PI
        elif ga < -_PI:
            ga += _TWO_PI

        # following: in view, in the band, not ahead of a walking person
        vx = ped_vel[b, 0, 0]
        vy = ped_vel[b, 0, 1]
        sp = math.sqrt(vx * vx + vy * vy)
        ahead = False
        if sp > c[C_WALKING] and d > 1e-9:
            ahead = -(dx * vx + dy * vy) / (d * sp) > c[C_COS_AHEAD]
        following = visible and c[C_BAND_LO] <= d <= c[C_BAND_HI] and not ahead
        if following and not resetting:
            ints[b, I_FOLLOW_STEPS] += 1

        if resetting:
            reward[b] = 0.0
            terminated[b] = False
            truncated[b] = False
            ints[b, I_SUCCESS] = 0
            ints[b, I_TIMEOUT] = 0
            ints[b, I_LOST] = 0
        else:
            hit = collided[b]
            same = src == ints[b, I_PREV_SOURCE]
            success = False
            lost = False
            r = c[C_STEP]
            if stage == _EXIT_STAGE:
                success = outside and not hit
                r += c[C_PROGRESS] * (fs[b, F_PREV_DIST] - gd)
            elif stage == _FIND_STAGE:
                success = visible and d <= c[C_FIND_RANGE] and not hit
                if same:
                    r += c[C_PROGRESS] * (fs[b, F_PREV_DIST] - gd)
                if newly_exited:
                    r += c[C_EXIT_BONUS]
            else:
                lost = not visible and ints[b, I_UNSEEN] >= c[C_LOSE_TIME] and not hit
                if following:
                    r += c[C_FOLLOW]
                elif visible and d < c[C_BAND_LO]:
                    r += c[C_TOO_CLOSE]
                elif same:
                    band = c[C_BAND_HI]
                    r += c[C_PROGRESS] * (max(0.0, fs[b, F_PREV_DIST] - band) - max(0.0, gd - band))
            if hit:
                r = c[C_COLLISION]
            elif success:
                r = c[C_SUCCESS] + (c[C_EXIT_BONUS] if newly_exited and stage == _FIND_STAGE else 0.0)
            elif lost:
                r = c[C_LOST]
            ended = hit or success or lost
            trunc = ints[b, I_STEPS] >= ints[b, I_MAX_STEPS] and not ended
            if stage == _FOLLOW_STAGE and trunc:
                success = ints[b, I_FOLLOW_STEPS] >= c[C_SUCCESS_SHARE] * ints[b, I_STEPS]
            reward[b] = r
            terminated[b] = ended
            truncated[b] = trunc
            ints[b, I_SUCCESS] = 1 if success else 0
            ints[b, I_TIMEOUT] = 1 if trunc else 0
            ints[b, I_LOST] = 1 if lost else 0
            prev_action[b] = actions[b]

            # the person's pauses (take effect from the next step on)
            s = ints[b, I_STEPS]
            k = ints[b, I_PAUSE_K]
            if ints[b, I_PAUSED] == 1:
                if s >= pauses[b, k, 1]:
                    j = ints[b, I_SAVED_K]
                    ped_wp[b, 0, j, 0] = fs[b, F_SAVED_X]
                    ped_wp[b, 0, j, 1] = fs[b, F_SAVED_Y]
                    ped_speed[b, 0] = fs[b, F_SAVED_SPEED]
                    ints[b, I_PAUSED] = 0
                    ints[b, I_PAUSE_K] = k + 1
            elif k < ints[b, I_N_PAUSES] and s >= pauses[b, k, 0]:
                j = ped_wp_index[b, 0]
                ints[b, I_SAVED_K] = j
                fs[b, F_SAVED_X] = ped_wp[b, 0, j, 0]
                fs[b, F_SAVED_Y] = ped_wp[b, 0, j, 1]
                fs[b, F_SAVED_SPEED] = ped_speed[b, 0]
                ped_wp[b, 0, j, 0] = qx
                ped_wp[b, 0, j, 1] = qy
                ped_speed[b, 0] = 0.0
                ints[b, I_PAUSED] = 1

        ints[b, I_SOURCE] = src
        ints[b, I_PREV_SOURCE] = src
        ints[b, I_VISIBLE] = 1 if visible else 0
        ints[b, I_FOLLOWING] = 1 if following else 0
        fs[b, F_PREV_DIST] = gd
        fs[b, F_GOAL_X] = gx
        fs[b, F_GOAL_Y] = gy
        fs[b, F_GOAL_DIST] = gd
        world_goal[b, 0] = gx
        world_goal[b, 1] = gy
        for k in range(scan64.shape[1]):
            scan32[b, k] = scan64[b, k]
        goal_obs[b, 0] = min(gd, c[C_MAX_GOAL])
        goal_obs[b, 1] = ga


@njit(cache=True)
def _step_batch(
    mask: NDArray[np.bool_], actions: NDArray[np.int64], table: NDArray[np.float64],
    command: NDArray[np.float64], pose: NDArray[np.float64], velocity: NDArray[np.float64],
    robot_params: NDArray[np.float64], goal: NDArray[np.float64], segs: NDArray[np.float64],
    n_segs: NDArray[np.int64], circles: NDArray[np.float64], n_circles: NDArray[np.int64],
    ped_pos: NDArray[np.float64], ped_vel: NDArray[np.float64], ped_radius: NDArray[np.float64],
    ped_speed: NDArray[np.float64], ped_wp: NDArray[np.float64], ped_n_wp: NDArray[np.int64],
    ped_wp_index: NDArray[np.int64], n_peds: NDArray[np.int64], crowd_params: NDArray[np.float64],
    beam_cos: NDArray[np.float64], beam_sin: NDArray[np.float64],
    lidar_params: NDArray[np.float64], scan64: NDArray[np.float64], collided: NDArray[np.bool_],
    min_ped: NDArray[np.float64], goal_polar: NDArray[np.float64], acc: NDArray[np.float64],
    consts: NDArray[np.float64], fs: NDArray[np.float64], ints: NDArray[np.int64],
    pauses: NDArray[np.int64], prev_action: NDArray[np.int64], scan32: NDArray[np.float32],
    goal_obs: NDArray[np.float32], reward: NDArray[np.float64], terminated: NDArray[np.bool_],
    truncated: NDArray[np.bool_],
) -> int:
    """One whole step of the ``mask`` rows in one call (one dispatch instead of several).

    Looks up each action's ``(v, ω)`` in ``table``, advances the worlds with the indoor
    env's :func:`~msviper_gym.envs.indoor.world.step_worlds` and runs :func:`_advance`.
    Returns the first ``mask`` row whose action is outside ``table`` (then nothing has
    moved), or -1.
    """
    n_actions = table.shape[0]
    for b in range(mask.shape[0]):
        if mask[b] and (actions[b] < 0 or actions[b] >= n_actions):
            return b
    for b in range(mask.shape[0]):
        a = actions[b] if mask[b] else 0
        command[b, 0] = table[a, 0]
        command[b, 1] = table[a, 1]
    step_worlds(mask, command, pose, velocity, robot_params, goal, segs, n_segs, circles,
                n_circles, ped_pos, ped_vel, ped_radius, ped_speed, ped_wp, ped_n_wp,
                ped_wp_index, n_peds, crowd_params, beam_cos, beam_sin, lidar_params, scan64,
                collided, min_ped, goal_polar, acc)
    _advance(mask, False, actions, pose, velocity, collided, segs, n_segs, circles, n_circles,
             ped_pos, ped_vel, ped_radius, ped_speed, ped_wp, ped_wp_index, consts, fs, ints,
             pauses, prev_action, scan64, scan32, goal_obs, reward, terminated, truncated, goal)
    return -1


def _constants(s: Scenario, dt: float, max_goal: float) -> NDArray[np.float64]:
    rw, f, t = s.rewards, s.following, s.target
    c = np.zeros(N_C)
    c[C_SUCCESS], c[C_COLLISION], c[C_PROGRESS], c[C_STEP] = rw.success, rw.collision, rw.progress, rw.step
    c[C_EXIT_BONUS], c[C_FOLLOW], c[C_TOO_CLOSE], c[C_LOST] = rw.exit_bonus, rw.follow, rw.too_close, rw.lost
    c[C_BAND_LO], c[C_BAND_HI] = f.band
    c[C_COS_AHEAD] = math.cos(math.radians(f.ahead_angle_deg))
    c[C_WALKING] = f.walking_speed
    c[C_FIND_RANGE], c[C_SUCCESS_SHARE] = f.find_range, f.success_share
    # memory and lose_time are counted in whole steps out of view
    c[C_LOSE_TIME] = round(f.lose_time / dt) if math.isfinite(f.lose_time) else math.inf
    c[C_EXIT_DEPTH] = f.exit_depth
    c[C_RANGE], c[C_HALF_FOV], c[C_MEMORY] = t.range, math.radians(t.fov_deg) / 2.0, round(t.memory / dt)
    c[C_DT], c[C_MAX_GOAL] = dt, max_goal
    return c


def pause_schedule(scenario: Scenario, dt: float, rng: np.random.Generator) -> NDArray[np.int64]:
    """The person's pauses of one episode: ``(P, 2)`` start and end steps, drawn from ``rng``."""
    t_cfg = scenario.target
    out = []
    if math.isfinite(t_cfg.pause_interval):
        t = 0.0
        while len(out) < _MAX_PAUSES:
            t += rng.exponential(t_cfg.pause_interval)
            if t >= scenario.time_limit:
                break
            length = rng.uniform(*t_cfg.pause_duration)
            start = max(1, round(t / dt))
            out.append((start, start + max(1, round(length / dt))))
            t += length
    return np.array(out, dtype=np.int64).reshape(-1, 2)


class FindFollowSimulation:
    """``N`` warehouses plus their episodes (see the module docstring).

    Parameters
    ----------
    num_envs:
        Number of worlds.
    scenarios:
        The parsed scenario file.
    scenario:
        The stage every world starts with (each world can switch at its own reset).
    action_set:
        ``"expanded"`` (15 actions) or ``"standard"`` (6).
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
        max_episode_steps: int | None = None,
    ) -> None:
        self.num_envs = n = int(num_envs)
        self.scenarios = scenarios
        scenarios.get(scenario)
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool) or int(max_episode_steps) < 1
        ):
            raise ScenarioError(f"max_episode_steps must be an integer >= 1, got {max_episode_steps!r}")
        self.step_cap = None if max_episode_steps is None else int(max_episode_steps)
        self.action_table: ActionTable = action_table(action_set)
        self.robot = scenarios.robot
        self.lidar_spec: LidarSpec = scenarios.lidar.spec()
        self.robot_params = self.robot.as_array()
        self.crowd_params = scenarios.social_force.as_array()
        self.beam_cos, self.beam_sin, self.lidar_params = beam_tables(self.lidar_spec)
        self.velocity_table = self.action_table.velocities(self.robot.max_linear, self.robot.max_angular)
        self.max_goal_distance = float(np.float32(scenarios.max_goal_distance()))
        self._constants = {
            name: _constants(s, self.robot.dt, self.max_goal_distance)
            for name, s in scenarios.scenarios.items()
        }

        self.world = WorldBatch(n, self.lidar_spec.n_beams, (192, 1, 4), max_waypoints=24)
        self.layouts: list[WarehouseLayout | None] = [None] * n
        self.scenario_names: list[str] = [scenario] * n
        self.consts = np.zeros((n, N_C))
        self.fs = np.zeros((n, N_F))
        self.ints = np.zeros((n, N_I), dtype=np.int64)
        self.pauses = np.zeros((n, _MAX_PAUSES + 1, 2), dtype=np.int64)
        self.prev_action = np.full(n, STOP_ACTION, dtype=np.int64)
        self.scan = np.zeros((n, self.lidar_spec.n_beams), dtype=np.float32)
        self.goal_obs = np.zeros((n, 2), dtype=np.float32)
        self._all = np.ones(n, dtype=np.bool_)
        self._none = np.zeros(n, dtype=np.bool_)
        self._command = np.zeros((n, 2))
        self._reward = np.zeros(n)
        self._terminated = np.zeros(n, dtype=np.bool_)
        self._truncated = np.zeros(n, dtype=np.bool_)
        self._stop = np.full(n, STOP_ACTION, dtype=np.int64)

    # ------------------------------------------------------------------------------------------
    def observation_space(self) -> spaces.Dict:
        """The raw observation space of one world (the indoor env's ``Dict``)."""
        return raw_observation_space(self.lidar_spec, self.action_table.n, self.max_goal_distance)

    def set_scenario(self, index: int, name: str) -> None:
        """Make world ``index`` run scenario ``name`` from its next reset on."""
        self.scenarios.get(name)
        self.scenario_names[index] = name

    def reset(
        self,
        indices: Sequence[int],
        rngs: Sequence[np.random.Generator],
        layouts: Sequence[WarehouseLayout | None] | None = None,
    ) -> None:
        """Start a new episode in each world of ``indices`` (drawing its warehouse from its rng)."""
        mask = self._none.copy()
        dt = self.robot.dt
        for k, i in enumerate(indices):
            scenario = self.scenarios.get(self.scenario_names[i])
            layout = layouts[k] if layouts is not None else None
            if layout is None:
                layout = sample_layout(scenario, self.robot, rngs[k])
            pauses = pause_schedule(scenario, dt, rngs[k])
            self.layouts[i] = layout
            self.world.load(i, layout.world)
            limit = scenario.max_steps(dt)
            fs = self.fs[i]
            ints = self.ints[i]
            fs[:] = 0.0
            ints[:] = 0
            ints[I_UNSEEN] = _NEVER
            fs[F_ROOM_X0:F_ROOM_Y1 + 1] = layout.rooms[layout.start_room]
            fs[F_EXIT_X:F_EXIT_Y + 1] = layout.exit_goal
            ints[I_MAX_STEPS] = limit if self.step_cap is None else min(limit, self.step_cap)
            ints[I_STAGE] = scenario.stage_code
            ints[I_EXITED] = 1 if scenario.stage == "follow" else 0
            ints[I_PREV_SOURCE] = -1
            ints[I_N_PAUSES] = len(pauses)
            self.pauses[i] = 0
            self.pauses[i, : len(pauses)] = pauses
            self.consts[i] = self._constants[scenario.name]
            mask[i] = True
        self.world.sense(mask, self.robot_params, self.beam_cos, self.beam_sin, self.lidar_params)
        self.prev_action[mask] = STOP_ACTION
        self._run(mask, True, self._stop)

    def _run(self, mask: NDArray[np.bool_], resetting: bool, actions: NDArray[np.int64]) -> None:
        w = self.world
        _advance(mask, resetting, actions, w.pose, w.velocity, w.collided, w.segments,
                 w.n_segments, w.circles, w.n_circles, w.ped_pos, w.ped_vel, w.ped_radius,
                 w.ped_speed, w.ped_waypoints, w.ped_wp_index, self.consts, self.fs, self.ints,
                 self.pauses, self.prev_action, w.scan, self.scan, self.goal_obs, self._reward,
                 self._terminated, self._truncated, w.goal)

    def step(
        self,
        actions: NDArray[np.integer],
        rngs: Sequence[np.random.Generator] | None = None,
        mask: NDArray[np.bool_] | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]]:
        """Advance the worlds of ``mask`` (all by default) by one action each.

        Returns ``(reward, terminated, truncated)`` for all ``N`` worlds (rows outside ``mask``
        are 0 / False); the arrays are buffers, overwritten by the next step. ``rngs`` is
        accepted for the indoor simulation's signature; a step draws no random numbers.
        """
        if mask is None:
            mask = self._all
        actions = np.asarray(actions, dtype=np.int64)
        if actions.shape != mask.shape:
            actions = np.ascontiguousarray(np.broadcast_to(actions, mask.shape))
        w = self.world
        b = _step_batch(mask, actions, self.velocity_table, self._command, w.pose, w.velocity,
                        self.robot_params, w.goal, w.segments, w.n_segments, w.circles,
                        w.n_circles, w.ped_pos, w.ped_vel, w.ped_radius, w.ped_speed,
                        w.ped_waypoints, w.ped_n_waypoints, w.ped_wp_index, w.n_peds,
                        self.crowd_params, self.beam_cos, self.beam_sin, self.lidar_params,
                        w.scan, w.collided, w.min_ped, w.goal_polar, w.acc, self.consts, self.fs,
                        self.ints, self.pauses, self.prev_action, self.scan, self.goal_obs,
                        self._reward, self._terminated, self._truncated)
        if b >= 0:
            raise InvalidActionError(
                f"action {int(actions[b])} (env {b}) is outside the {self.action_table.name!r} "
                f"action set (ids 0..{self.velocity_table.shape[0] - 1})"
            )
        return self._reward, self._terminated, self._truncated

    # ------------------------------------------------------------------------------------------
    def following_share(self, i: int) -> float:
        """The share of world ``i``'s steps this episode spent following (0 before a step)."""
        steps = self.ints[i, I_STEPS]
        return float(self.ints[i, I_FOLLOW_STEPS] / steps) if steps else 0.0

    def info(self, i: int) -> dict[str, Any]:
        """The info dict of world ``i`` after its latest reset or step."""
        world = self.world
        ints = self.ints[i].tolist()  # Python ints and floats: cheaper to read one by one
        fs = self.fs[i].tolist()
        velocity = world.velocity[i].copy()
        steps = ints[I_STEPS]
        return {
            "is_success": bool(ints[I_SUCCESS]),
            "collision": bool(world.collided[i]),
            "timeout": bool(ints[I_TIMEOUT]),
            "lost": bool(ints[I_LOST]),
            "target_visible": bool(ints[I_VISIBLE]),
            "target_distance": fs[F_TDIST],
            "following": bool(ints[I_FOLLOWING]),
            "following_share": ints[I_FOLLOW_STEPS] / steps if steps else 0.0,
            "goal_source": GOAL_SOURCES[ints[I_SOURCE]],
            "goal_distance": fs[F_GOAL_DIST],
            "exited": bool(ints[I_EXITED]),
            "path_length": fs[F_PATH],
            "min_ped_distance": float(world.min_ped[i]),
            "executed_velocity": velocity,
            "stopped": abs(float(velocity[0])) < self.robot.stop_threshold,
            "scenario": self.scenario_names[i],
        }

    def batch_info(self) -> dict[str, Any]:
        """The info of all worlds in Gymnasium's vector format (arrays plus ``_key`` masks)."""
        world = self.world
        ints = self.ints
        steps = ints[:, I_STEPS]
        share = np.divide(ints[:, I_FOLLOW_STEPS], steps, out=np.zeros(self.num_envs),
                          where=steps > 0)
        info: dict[str, Any] = {
            "is_success": ints[:, I_SUCCESS] == 1,
            "collision": world.collided.copy(),
            "timeout": ints[:, I_TIMEOUT] == 1,
            "lost": ints[:, I_LOST] == 1,
            "target_visible": ints[:, I_VISIBLE] == 1,
            "target_distance": self.fs[:, F_TDIST].copy(),
            "following": ints[:, I_FOLLOWING] == 1,
            "following_share": share,
            "goal_source": _SOURCE_NAMES[ints[:, I_SOURCE]],
            "goal_distance": self.fs[:, F_GOAL_DIST].copy(),
            "exited": ints[:, I_EXITED] == 1,
            "path_length": self.fs[:, F_PATH].copy(),
            "min_ped_distance": world.min_ped.copy(),
            "executed_velocity": world.velocity.copy(),
            "stopped": np.abs(world.velocity[:, 0]) < self.robot.stop_threshold,
            "scenario": np.array(self.scenario_names, dtype=object),
        }
        mask = np.ones(self.num_envs, dtype=np.bool_)
        for key in list(info):
            info[f"_{key}"] = mask
        return info
