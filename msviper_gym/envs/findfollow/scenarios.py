"""Load and validate the scenario file of the find-and-follow env (``envs/findfollow.toml``).

The file holds everything about ``MSViper/FindFollow-v0`` that is data rather than code: the
robot, the lidar and the social-force constants (the same tables, keys and checks as
``envs/indoor.toml``), and one table per stage of the task (``exit``, ``find``, ``follow``):
the warehouse to generate, the person and the target detector, the following band, the
rewards, the time limit, plus the curriculum order and its training budgets.

Every key is checked, with the value checkers every family shares
(:mod:`msviper_gym.envs._scenario_file`, raising the indoor loader's :class:`ScenarioError`); a
mistake is one line naming the file, the key, what
was found and the valid range (the nearest valid name for a typo). Settings that cannot produce
a world - a door narrower than the robot needs, a warehouse too small for its grid of rooms -
are refused here, before any episode runs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from msviper_gym.envs._scenario_file import (
    Checker,
    Count,
    Range,
    ScenarioSetChecks,
    check_header,
    merge_scenario,
    read_curriculum,
    read_toml,
    resolve_scenario_file,
)
from msviper_gym.envs.indoor.scenarios import (
    READER,
    LidarConfig,
    RobotConfig,
    ScenarioError,
    SocialForceConfig,
    read_robot_lidar_social,
)
from msviper_gym.errors import UnknownScenarioError

__all__ = [
    "STAGES",
    "FollowConfig",
    "RewardConfig",
    "Scenario",
    "ScenarioError",
    "ScenarioSet",
    "TargetConfig",
    "UnknownScenarioError",
    "WarehouseConfig",
    "load_scenarios",
    "parse_scenarios",
]

SCHEMA_VERSION = 1
DEFAULT_SCENARIO_FILE = "findfollow.toml"
#: The stages of the task, in the order of their kernel codes (0, 1, 2).
STAGES = ("exit", "find", "follow")
#: Most rooms a person's route visits on its way out (it walks back the same way).
MAX_ROUTE_ROOMS = 6
#: Slack (m) a door must leave beside the robot: the free width is at least 2 r + this.
DOOR_SLACK = 0.2
#: The smallest room side (m) a warehouse may have.
MIN_ROOM_SIDE = 3.0


@dataclass(frozen=True)
class WarehouseConfig:
    """The procedural warehouse: a grid of rooms joined by doors, shelves and loose boxes."""

    size: tuple[float, float] = (16.0, 12.0)
    grid: tuple[int, int] = (2, 3)
    split_jitter: float = 0.15
    wall_thickness: float = 0.15
    door_width: Range = (1.0, 1.4)
    door_margin: float = 0.5
    extra_doors: float = 0.3
    shelf_rooms: float = 0.5
    shelf_depth: Range = (0.4, 0.6)
    aisle_width: Range = (1.0, 1.4)
    shelf_margin: float = 1.0
    boxes: Count = (1, 3)
    box_size: Range = (0.3, 0.9)
    door_keepout: float = 1.0
    clearance: float = 0.4
    tries: int = 50

    def room_sides(self) -> tuple[float, float]:
        """The smallest (width, height) a room can get (after the walls' jitter)."""
        rows, cols = self.grid
        f = 1.0 - self.split_jitter
        return self.size[0] / cols * f, self.size[1] / rows * f


@dataclass(frozen=True)
class TargetConfig:
    """The person to find and follow, and the robot's detector of them."""

    radius: Range = (0.25, 0.3)
    speed: Range = (0.5, 0.8)
    rooms: Count = (2, 4)
    pause_interval: float = 15.0
    pause_duration: Range = (1.0, 4.0)
    fov_deg: float = 120.0
    range: float = 6.0
    memory: float = 3.0
    door_offset: float = 0.6
    start_keepout: float = 1.0


@dataclass(frozen=True)
class FollowConfig:
    """What counts as exiting, finding and following."""

    band: Range = (0.8, 2.0)
    ahead_angle_deg: float = 60.0
    walking_speed: float = 0.1
    find_range: float = 3.0
    success_share: float = 0.7
    lose_time: float = 10.0
    start_gap: Range = (1.2, 1.8)
    exit_depth: float = 0.4


@dataclass(frozen=True)
class RewardConfig:
    """Reward constants of one stage (see the env's class docstring for when each applies)."""

    success: float = 20.0
    collision: float = -20.0
    progress: float = 0.2
    step: float = 0.0
    exit_bonus: float = 0.0
    follow: float = 0.0
    too_close: float = 0.0
    lost: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """One stage of the find-and-follow task: how to draw a world and how an episode runs."""

    name: str
    stage: str = "follow"
    description: str = ""
    time_limit: float = 60.0
    workers: Count = (0, 0)
    warehouse: WarehouseConfig = field(default_factory=WarehouseConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    following: FollowConfig = field(default_factory=FollowConfig)
    rewards: RewardConfig = field(default_factory=RewardConfig)

    @property
    def stage_code(self) -> int:
        """The stage's index in :data:`STAGES` (what the kernels read)."""
        return STAGES.index(self.stage)

    def max_steps(self, dt: float) -> int:
        """The time limit in control steps (rounded to the nearest step)."""
        return max(1, round(self.time_limit / dt))

    def max_goal_distance(self) -> float:
        """An upper bound on any goal distance: the warehouse diagonal."""
        return math.hypot(*self.warehouse.size)


@dataclass(frozen=True)
class ScenarioSet(ScenarioSetChecks):
    """A parsed find-and-follow scenario file: shared settings, the stages and the curriculum."""

    scenarios: Mapping[str, Scenario]
    robot: RobotConfig = field(default_factory=RobotConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    social_force: SocialForceConfig = field(default_factory=SocialForceConfig)
    curriculum: tuple[str, ...] = ()
    stress: tuple[str, ...] = ()
    #: Training budget (env steps) of each curriculum stage, in ``curriculum`` order.
    timesteps: tuple[int, ...] = ()
    source: str = "<code>"

    def __post_init__(self) -> None:
        self.check_scenarios(ScenarioError)

    def get(self, name: str) -> Scenario:
        """The scenario called ``name``; an unknown name raises :class:`UnknownScenarioError`."""
        return super().get(name)

    def max_episode_steps(self) -> int:
        """The longest time limit of any scenario, in control steps."""
        return max(s.max_steps(self.robot.dt) for s in self.scenarios.values())

    def max_goal_distance(self) -> float:
        """An upper bound on the robot-goal distance in any scenario (the largest diagonal)."""
        return max(s.max_goal_distance() for s in self.scenarios.values())


# ---------------------------------------------------------------------------------------------
# Parsing.

_float = READER.float_
_positive = READER.positive
_int = READER.int_
_range = READER.range_
_count = READER.count
_pair = READER.pair
_str = READER.str_
_choice = READER.choice


def _grid(where: str, value: Any) -> tuple[int, int]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ScenarioError(f"{where}: expected [rows, columns], got {value!r}")
    return (_int(1)(where, value[0]), _int(1)(where, value[1]))


_WAREHOUSE: dict[str, Checker] = {
    "size": _pair,
    "grid": _grid,
    "split_jitter": _float(0.0, 0.5),
    "wall_thickness": _float(0.02, 0.5),
    "door_width": _range(0.01),
    "door_margin": _float(0.0),
    "extra_doors": _float(0.0, 1.0),
    "shelf_rooms": _float(0.0, 1.0),
    "shelf_depth": _range(0.05),
    "aisle_width": _range(0.01),
    "shelf_margin": _float(0.0),
    "boxes": _count,
    "box_size": _range(0.05),
    "door_keepout": _float(0.0),
    "clearance": _float(0.0),
    "tries": _int(1),
}
_TARGET: dict[str, Checker] = {
    "radius": _range(0.05),
    "speed": _range(0.05),
    "rooms": _count,
    "pause_interval": _positive(finite=False),
    "pause_duration": _range(0.0),
    "fov_deg": _float(1.0, 360.0),
    "range": _positive(),
    "memory": _float(0.0),
    "door_offset": _float(0.0, 2.0),
    "start_keepout": _float(0.0),
}
_FOLLOWING: dict[str, Checker] = {
    "band": _range(0.0),
    "ahead_angle_deg": _float(0.0, 180.0),
    "walking_speed": _float(0.0),
    "find_range": _positive(),
    "success_share": _float(0.0, 1.0),
    "lose_time": _positive(finite=False),
    "start_gap": _range(0.0),
    "exit_depth": _float(0.0),
}
_REWARDS: dict[str, Checker] = {name: _float() for name in RewardConfig.__dataclass_fields__}
_SCALARS: dict[str, Checker] = {
    "stage": _choice(*STAGES),
    "description": _str,
    "time_limit": _positive(),
    "workers": _count,
}
_TABLES: dict[str, tuple[dict[str, Checker], type]] = {
    "warehouse": (_WAREHOUSE, WarehouseConfig),
    "target": (_TARGET, TargetConfig),
    "following": (_FOLLOWING, FollowConfig),
    "rewards": (_REWARDS, RewardConfig),
}
_TOP = ("schema_version", "robot", "lidar", "social_force", "curriculum", "defaults", "scenarios")

_SCHEMAS = {key: schema for key, (schema, _) in _TABLES.items()}
_RECORDS = {key: cls for key, (_, cls) in _TABLES.items()}


def _build_scenario(where: str, name: str, defaults: dict, own: dict, robot: RobotConfig) -> Scenario:
    scenario = Scenario(name=name, **merge_scenario(defaults, own, _SCALARS, _RECORDS))
    check_feasible(where, scenario, robot)
    return scenario


def check_feasible(where: str, s: Scenario, robot: RobotConfig) -> None:
    """Refuse settings that cannot produce a world, naming the key and its valid range."""
    w = s.warehouse
    rows, cols = w.grid
    if rows * cols < 2:
        raise ScenarioError(
            f"{where}.warehouse.grid: {list(w.grid)} gives {rows * cols} room; expected at least "
            f"2 rooms (the start room and one for the person)"
        )
    door_hi = max(w.door_width[1], w.door_width[0])
    need_side = max(MIN_ROOM_SIDE, door_hi + 2.0 * w.door_margin + w.wall_thickness)
    min_w, min_h = w.room_sides()
    if min_w < need_side or min_h < need_side:
        f = 1.0 - w.split_jitter
        need = [math.ceil(10 * need_side * cols / f) / 10, math.ceil(10 * need_side * rows / f) / 10]
        raise ScenarioError(
            f"{where}.warehouse.size: {w.size[0]} x {w.size[1]} m is too small for {rows} x {cols} "
            f"rooms of at least {need_side:.2f} m (split_jitter {w.split_jitter}); expected "
            f"size >= {need}"
        )
    door_lo = 2.0 * robot.radius + DOOR_SLACK
    door_max = min(min_w, min_h) - 2.0 * w.door_margin - w.wall_thickness
    if not door_lo <= w.door_width[0] <= door_max:
        raise ScenarioError(
            f"{where}.warehouse.door_width: {list(w.door_width)} m does not fit; expected "
            f"[low, high] within [{door_lo:.2f}, {door_max:.2f}] m (the robot's diameter "
            f"{2 * robot.radius:.2f} m plus {DOOR_SLACK} m, up to the smallest room side less "
            f"the door margins)"
        )
    if w.door_width[1] > door_max:
        raise ScenarioError(
            f"{where}.warehouse.door_width: high end {w.door_width[1]} m does not fit; expected "
            f"at most {door_max:.2f} m"
        )
    if w.shelf_margin < 2.0 * robot.radius + 0.1:
        raise ScenarioError(
            f"{where}.warehouse.shelf_margin: {w.shelf_margin} m leaves no way round the shelves; "
            f"expected >= {2.0 * robot.radius + 0.1:.2f} m"
        )
    if w.aisle_width[0] < 2.0 * robot.radius + 0.1:
        raise ScenarioError(
            f"{where}.warehouse.aisle_width: {list(w.aisle_width)} m is narrower than the robot "
            f"needs; expected a low end >= {2.0 * robot.radius + 0.1:.2f} m"
        )
    t = s.target
    if t.rooms[0] < 1 or t.rooms[1] > MAX_ROUTE_ROOMS:
        raise ScenarioError(
            f"{where}.target.rooms: {list(t.rooms)}; expected a count within [1, {MAX_ROUTE_ROOMS}]"
        )
    if 2.0 * t.radius[1] + 0.1 > w.door_width[0]:
        raise ScenarioError(
            f"{where}.target.radius: {list(t.radius)} m is too wide for doors of "
            f"{w.door_width[0]} m; expected a high end <= {(w.door_width[0] - 0.1) / 2:.2f} m"
        )
    f = s.following
    if f.band[0] <= robot.radius + t.radius[1]:
        raise ScenarioError(
            f"{where}.following.band: {list(f.band)} m; expected a low end > "
            f"{robot.radius + t.radius[1]:.2f} m (robot and person radii: closer is a collision)"
        )
    if f.band[1] > t.range:
        raise ScenarioError(
            f"{where}.following.band: {list(f.band)} m reaches beyond the detector's range "
            f"{t.range} m; expected a high end <= target.range"
        )
    if f.find_range > t.range:
        raise ScenarioError(
            f"{where}.following.find_range: {f.find_range} m; expected <= target.range ({t.range} m)"
        )
    if f.start_gap[0] <= robot.radius + t.radius[1]:
        raise ScenarioError(
            f"{where}.following.start_gap: {list(f.start_gap)} m; expected a low end > "
            f"{robot.radius + t.radius[1]:.2f} m"
        )


def parse_scenarios(data: Mapping[str, Any], source: str = "<data>") -> ScenarioSet:
    """Validate the parsed TOML ``data`` of a scenario file and build the :class:`ScenarioSet`."""
    check_header(data, source, _TOP, SCHEMA_VERSION, ScenarioError)
    robot, lidar, social = read_robot_lidar_social(data, source)
    curriculum = read_curriculum(data, source, READER)
    defaults = READER.scenario_table(f"{source}: [defaults]", data.get("defaults", {}), _SCALARS, _SCHEMAS)
    tables = data.get("scenarios", {})
    if not isinstance(tables, Mapping) or not tables:
        raise ScenarioError(f"{source}: expected at least one [scenarios.<name>] table")
    scenarios: dict[str, Scenario] = {}
    for name, table in tables.items():
        where = f"{source}: [scenarios.{name}]"
        own = READER.scenario_table(where, table, _SCALARS, _SCHEMAS)
        scenarios[name] = _build_scenario(where, name, defaults, own, robot)
    return ScenarioSet(
        scenarios=scenarios,
        robot=robot,
        lidar=lidar,
        social_force=social,
        curriculum=curriculum.get("order", ()),
        stress=curriculum.get("stress", ()),
        timesteps=curriculum.get("timesteps", ()),
        source=source,
    )


@lru_cache(maxsize=16)
def _load_cached(path: str, mtime_ns: int) -> ScenarioSet:
    return parse_scenarios(read_toml(path, ScenarioError), source=path)


def load_scenarios(path: str | Path | ScenarioSet | None = None) -> ScenarioSet:
    """Load a find-and-follow scenario file (default: the packaged ``envs/findfollow.toml``).

    ``path`` may be a file path, the name of a packaged file (``"findfollow"``), or an already
    built :class:`ScenarioSet`, returned as is. Files are parsed once per modification time.
    """
    if isinstance(path, ScenarioSet):
        return path
    resolved = resolve_scenario_file(path, DEFAULT_SCENARIO_FILE)
    return _load_cached(str(resolved), resolved.stat().st_mtime_ns)
