"""Load and validate the scenario file of the indoor env (``envs/indoor.toml``).

The file holds everything about the indoor env that is data rather than code: the robot, the
lidar, the reward constants, the social-force constants, the curriculum order and one table per
scenario (room size, goal distances, obstacle and pedestrian counts, the stress structures). It
is parsed once into frozen dataclasses; every key is checked, and a mistake is reported with the
file, the key, what was found and what was expected (with the nearest valid name for a typo).

Scenarios are injected, not subclassed (Jumanji's style): the env takes a :class:`ScenarioSet`
(or a path to a file in this format) and samples worlds from it with
:func:`msviper_gym.envs.indoor.generator.sample_layout`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from msviper_gym.envs._scenario_file import (
    Checker,
    Count,
    Range,
    ScenarioSetChecks,
    ValueReader,
    check_header,
    merge_scenario,
    read_curriculum,
    read_toml,
    resolve_scenario_file,
)
from msviper_gym.errors import MsviperError, UnknownScenarioError
from msviper_gym.sensors import LidarSpec

__all__ = [
    "BlockadeConfig",
    "DoorwayConfig",
    "LidarConfig",
    "ObstacleConfig",
    "PedestrianConfig",
    "RewardConfig",
    "RobotConfig",
    "Scenario",
    "ScenarioError",
    "ScenarioSet",
    "SocialForceConfig",
    "UnknownScenarioError",
    "load_scenarios",
    "parse_scenarios",
    "read_robot_lidar_social",
]

SCHEMA_VERSION = 1
#: The file an :class:`~msviper_gym.envs.indoor.IndoorEnv` built directly (not by ``gym.make``)
#: reads; ``gym.make`` passes the ``scenario_file`` that ``registry.toml`` names.
DEFAULT_SCENARIO_FILE = "indoor.toml"


class ScenarioError(MsviperError, ValueError):
    """A scenario file (or a scenario table given in code) is malformed."""


# ---------------------------------------------------------------------------------------------
# Value checkers (shared by the families; see :mod:`msviper_gym.envs._scenario_file`): each takes
# (where, value) and returns the normalised value or raises :class:`ScenarioError`.

#: The value checkers of this file (and of ``envs/findfollow.toml``), raising ScenarioError.
READER = ValueReader(ScenarioError)
_float = READER.float_
_positive = READER.positive
_int = READER.int_
_range = READER.range_
_count = READER.count
_pair = READER.pair
_bool = READER.bool_
_str = READER.str_
_choice = READER.choice
_table = READER.table


# ---------------------------------------------------------------------------------------------
# The configuration records.


@dataclass(frozen=True)
class RobotConfig:
    """The differential-drive robot: a disc that executes (v, ω) commands every ``dt``."""

    radius: float = 0.2
    max_linear: float = 0.5
    max_angular: float = 1.5
    dt: float = 0.1
    max_linear_accel: float = math.inf
    max_angular_accel: float = math.inf
    stop_threshold: float = 0.05

    def as_array(self) -> np.ndarray:
        """The parameters in the order the world kernel reads them."""
        return np.array(
            [self.radius, self.dt, self.max_linear_accel, self.max_angular_accel], dtype=np.float64
        )


@dataclass(frozen=True)
class LidarConfig:
    """The planar lidar: its geometry plus per-beam Gaussian noise and dropout."""

    n_beams: int = 512
    fov_deg: tuple[float, float] = (-120.0, 120.0)
    max_range: float = 4.0
    noise_std: float = 0.0
    dropout: float = 0.0

    def spec(self) -> LidarSpec:
        """The :class:`~msviper_gym.sensors.LidarSpec` (exactly the default one for ±120°)."""
        if self.fov_deg == (-120.0, 120.0):
            fov = LidarSpec().fov
        else:
            fov = (math.radians(self.fov_deg[0]), math.radians(self.fov_deg[1]))
        return LidarSpec(n_beams=self.n_beams, fov=fov, max_range=self.max_range)


@dataclass(frozen=True)
class RewardConfig:
    """Reward constants: +goal, collision (negative), progress × metres gained, per-step term."""

    goal: float = 20.0
    collision: float = -20.0
    progress: float = 0.2
    step: float = 0.0


@dataclass(frozen=True)
class SocialForceConfig:
    """Constants of the pedestrians' social-force model (accelerations per unit mass)."""

    tau: float = 0.5
    ped_strength: float = 5.0
    ped_range: float = 0.3
    anisotropy: float = 0.35
    obstacle_strength: float = 10.0
    obstacle_range: float = 0.2
    robot_strength: float = 3.0
    robot_range: float = 0.3
    cutoff: float = 2.0
    max_speed_factor: float = 1.3
    waypoint_radius: float = 0.3
    hold_gain: float = 2.0
    hold_speed: float = 0.3

    def as_array(self) -> np.ndarray:
        """The constants in the order the crowd kernel reads them (see ``crowd.py``)."""
        return np.array(
            [
                self.tau,
                self.ped_strength,
                self.ped_range,
                self.anisotropy,
                self.obstacle_strength,
                self.obstacle_range,
                self.robot_strength,
                self.robot_range,
                self.cutoff,
                self.max_speed_factor,
                self.waypoint_radius,
                self.hold_gain,
                self.hold_speed,
            ],
            dtype=np.float64,
        )


@dataclass(frozen=True)
class ObstacleConfig:
    """Random static obstacles: boxes (4 one-sided segments each) and pillars (circles)."""

    boxes: Count = (0, 0)
    box_size: Range = (0.4, 1.2)
    box_rotation: bool = True
    pillars: Count = (0, 0)
    pillar_radius: Range = (0.15, 0.4)
    on_path: float = 0.0


@dataclass(frozen=True)
class PedestrianConfig:
    """Walking pedestrians (looping through waypoints) and standing ones (holding a spot)."""

    walking: Count = (0, 0)
    standing: Count = (0, 0)
    speed: Range = (0.5, 1.0)
    radius: Range = (0.25, 0.3)
    waypoints: Count = (2, 3)
    crossing: float = 0.5
    standing_on_path: float = 0.0


@dataclass(frozen=True)
class BlockadeConfig:
    """A row of people, pillars or a thin wall across the direct path, with gaps at its ends."""

    kind: str = "people"
    length: Range = (2.5, 3.5)
    spacing: float = 0.55
    offset: float = 0.8
    gap: float = 1.2
    radius: Range = (0.25, 0.3)

    def max_elements(self) -> int:
        """The most people or pillars a row can hold."""
        if self.kind == "wall":
            return 0
        return math.floor(self.length[1] / self.spacing) + 1


@dataclass(frozen=True)
class DoorwayConfig:
    """A wall across the room with one opening; start and goal lie on opposite sides."""

    width: Range = (0.7, 1.0)
    depth: Range = (0.15, 1.5)
    position: Range = (0.35, 0.65)
    margin: float = 1.0


@dataclass(frozen=True)
class Scenario:
    """One stage of the indoor env: how to sample a world and when an episode ends."""

    name: str
    description: str = ""
    time_limit: float = 60.0
    room: tuple[float, float] = (10.0, 10.0)
    goal_distance: Range = (3.0, 8.0)
    goal_radius: float = 0.3
    heading_noise: float = math.pi
    clearance: float = 0.5
    obstacles: ObstacleConfig = field(default_factory=ObstacleConfig)
    pedestrians: PedestrianConfig = field(default_factory=PedestrianConfig)
    blockade: BlockadeConfig | None = None
    doorway: DoorwayConfig | None = None

    def max_steps(self, dt: float) -> int:
        """The time limit in control steps (rounded to the nearest step)."""
        return max(1, round(self.time_limit / dt))

    def capacity(self) -> tuple[int, int, int]:
        """Upper bounds on (segments, circles, pedestrians) of a world of this scenario."""
        segments = 4 + 4 * self.obstacles.boxes[1]
        circles = self.obstacles.pillars[1]
        peds = self.pedestrians.walking[1] + self.pedestrians.standing[1]
        if self.doorway is not None:
            segments += 8
        if self.blockade is not None:
            if self.blockade.kind == "wall":
                segments += 4
            elif self.blockade.kind == "pillars":
                circles += self.blockade.max_elements()
            else:
                peds += self.blockade.max_elements()
        return segments, circles, peds


@dataclass(frozen=True)
class ScenarioSet(ScenarioSetChecks):
    """A parsed scenario file: shared settings plus the named scenarios and the curriculum."""

    scenarios: Mapping[str, Scenario]
    robot: RobotConfig = field(default_factory=RobotConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    rewards: RewardConfig = field(default_factory=RewardConfig)
    social_force: SocialForceConfig = field(default_factory=SocialForceConfig)
    curriculum: tuple[str, ...] = ()
    stress: tuple[str, ...] = ()
    #: Training budget (env steps) of each curriculum stage, in ``curriculum`` order; empty
    #: when the file gives none.
    timesteps: tuple[int, ...] = ()
    source: str = "<code>"

    def __post_init__(self) -> None:
        self.check_scenarios(ScenarioError)
        if any(t <= 0 for t in self.timesteps):
            raise ScenarioError(
                f"{self.source}: curriculum.timesteps must be positive, got {list(self.timesteps)}"
            )
        for name, scenario in self.scenarios.items():
            _check_placements(f"{self.source}: [scenarios.{name}]", scenario, self.robot)

    def get(self, name: str) -> Scenario:
        """The scenario called ``name``; an unknown name raises :class:`UnknownScenarioError`."""
        return super().get(name)

    def capacity(self) -> tuple[int, int, int]:
        """(segments, circles, pedestrians) large enough for a world of any scenario."""
        caps = np.array([s.capacity() for s in self.scenarios.values()])
        return tuple(int(c) for c in caps.max(axis=0))  # type: ignore[return-value]

    def max_episode_steps(self) -> int:
        """The longest time limit of any scenario, in control steps."""
        return max(s.max_steps(self.robot.dt) for s in self.scenarios.values())

    def max_goal_distance(self) -> float:
        """An upper bound on the robot-goal distance in any scenario (the largest room diagonal)."""
        return max(math.hypot(*s.room) for s in self.scenarios.values())


# ---------------------------------------------------------------------------------------------
# Parsing.

_ROBOT = {
    "radius": _positive(),
    "max_linear": _positive(),
    "max_angular": _positive(),
    "dt": _positive(),
    "max_linear_accel": _positive(finite=False),
    "max_angular_accel": _positive(finite=False),
    "stop_threshold": _float(0.0),
}
_LIDAR = {
    "n_beams": _int(1),
    "fov_deg": _range(-360.0),
    "max_range": _positive(),
    "noise_std": _float(0.0),
    "dropout": _float(0.0, 1.0),
}
_REWARDS = {
    "goal": _float(),
    "collision": _float(),
    "progress": _float(),
    "step": _float(),
}
_SOCIAL = {name: _float(0.0) for name in SocialForceConfig.__dataclass_fields__}
_SOCIAL.update(tau=_positive(), ped_range=_positive(), obstacle_range=_positive(),
               robot_range=_positive(), anisotropy=_float(0.0, 1.0))
_OBSTACLES = {
    "boxes": _count,
    "box_size": _range(0.01),
    "box_rotation": _bool,
    "pillars": _count,
    "pillar_radius": _range(0.01),
    "on_path": _float(0.0, 1.0),
}
_PEDESTRIANS = {
    "walking": _count,
    "standing": _count,
    "speed": _range(0.0),
    "radius": _range(0.01),
    "waypoints": _count,
    "crossing": _float(0.0, 1.0),
    "standing_on_path": _float(0.0, 1.0),
}
_BLOCKADE = {
    "kind": _choice("people", "pillars", "wall"),
    "length": _range(0.1),
    "spacing": _positive(),
    "offset": _float(0.0),
    "gap": _float(0.0),
    "radius": _range(0.01),
}
_DOORWAY = {
    "width": _range(0.01),
    "depth": _range(0.01),
    "position": _range(0.0),
    "margin": _float(0.0),
}
_SCENARIO_SCALARS: dict[str, Checker] = {
    "description": _str,
    "time_limit": _positive(),
    "room": _pair,
    "goal_distance": _range(0.0),
    "goal_radius": _positive(),
    "heading_noise": _float(0.0, math.pi),
    "clearance": _float(0.0),
}
_SCENARIO_TABLES: dict[str, tuple[dict[str, Checker], type]] = {
    "obstacles": (_OBSTACLES, ObstacleConfig),
    "pedestrians": (_PEDESTRIANS, PedestrianConfig),
    "blockade": (_BLOCKADE, BlockadeConfig),
    "doorway": (_DOORWAY, DoorwayConfig),
}
_TOP = ("schema_version", "robot", "lidar", "rewards", "social_force", "curriculum",
        "defaults", "scenarios")


_SCENARIO_SCHEMAS = {key: schema for key, (schema, _) in _SCENARIO_TABLES.items()}
_SCENARIO_RECORDS = {key: cls for key, (_, cls) in _SCENARIO_TABLES.items()}


def _check_scenario_table(where: str, table: Any) -> dict[str, Any]:
    return READER.scenario_table(where, table, _SCENARIO_SCALARS, _SCENARIO_SCHEMAS)


def _build_scenario(where: str, name: str, defaults: dict, own: dict) -> Scenario:
    scenario = Scenario(name=name, **merge_scenario(defaults, own, _SCENARIO_SCALARS, _SCENARIO_RECORDS))
    _check_feasible(where, scenario)
    return scenario


def _check_feasible(where: str, s: Scenario) -> None:
    """Catch settings that cannot produce a world (so that sampling never loops forever)."""
    width, height = s.room
    diag = math.hypot(width, height)
    if s.goal_distance[0] > 0.9 * diag:
        raise ScenarioError(
            f"{where}.goal_distance: low end {s.goal_distance[0]} m cannot fit in a "
            f"{width} x {height} m room"
        )
    if s.pedestrians.waypoints[1] > 8:
        raise ScenarioError(f"{where}.pedestrians.waypoints: at most 8 per walker, got {s.pedestrians.waypoints}")
    if min(width, height) < 2.0:
        raise ScenarioError(f"{where}.room: needs at least 2 m on each side, got {s.room}")
    if s.doorway is not None:
        d = s.doorway
        if d.position[0] <= 0.0 or d.position[1] >= 1.0:
            raise ScenarioError(f"{where}.doorway.position: expected fractions in (0, 1), got {d.position}")
        if d.width[1] + 2 * d.margin >= height:
            raise ScenarioError(f"{where}.doorway: opening plus margins exceed the room height {height}")
    if s.blockade is not None and s.blockade.length[1] + 2 * s.blockade.gap >= max(width, height):
        raise ScenarioError(f"{where}.blockade: the row and its gaps cannot fit in the room {s.room}")


#: Most pedestrians (walking, standing and a blockade's people together) a world may hold, and
#: most static obstacles (boxes, pillars and a blockade's pillars).
MAX_PEDESTRIANS = 200
MAX_OBSTACLES = 200


def _check_placements(where: str, s: Scenario, robot: RobotConfig) -> None:
    """Refuse a scenario whose placements cannot all be made inside its room, before any
    episode: the robot and the goal (``robot.radius + clearance`` from every wall, and
    ``goal_distance`` apart), the doorway's two sides, and bounded numbers of pedestrians and
    obstacles. Each message names the key at fault."""
    width, height = s.room
    margin = robot.radius + s.clearance
    if min(width, height) <= 2 * margin:
        raise ScenarioError(
            f"{where}.clearance: {s.clearance:g} m of clearance plus the robot's "
            f"{robot.radius:g} m radius leave no place for the robot or the goal in the "
            f"{width:g} x {height:g} m room (each side must exceed {2 * margin:g} m)"
        )
    if s.doorway is not None:
        d = s.doorway
        left = d.position[0] * width - d.depth[1] / 2.0
        right = width - (d.position[1] * width + d.depth[1] / 2.0)
        if min(left, right) <= 2 * margin:
            raise ScenarioError(
                f"{where}.doorway.position: with its wall at {d.position[0]:g}-{d.position[1]:g} "
                f"of the {width:g} m width (up to {d.depth[1]:g} m deep), one side is "
                f"{min(left, right):.2f} m wide, too narrow for the robot and its clearance "
                f"({2 * margin:g} m)"
            )
    reach = math.hypot(width - 2 * margin, height - 2 * margin)
    if s.goal_distance[0] > reach:
        raise ScenarioError(
            f"{where}.goal_distance: the low end {s.goal_distance[0]:g} m is farther than any "
            f"two free points of the {width:g} x {height:g} m room ({reach:.2f} m with "
            f"{margin:g} m kept from the walls)"
        )
    p, b = s.pedestrians, s.blockade
    blockade_people = b.max_elements() if b is not None and b.kind == "people" else 0
    blockade_pillars = b.max_elements() if b is not None and b.kind == "pillars" else 0
    if b is not None and max(blockade_people, blockade_pillars) > MAX_PEDESTRIANS:
        raise ScenarioError(
            f"{where}.blockade.spacing: {b.spacing:g} m along a row of up to {b.length[1]:g} m "
            f"makes {b.max_elements()} {b.kind}; at most {MAX_PEDESTRIANS} are supported (use "
            'a larger spacing, or kind = "wall")'
        )
    people = p.walking[1] + p.standing[1] + blockade_people
    if people > MAX_PEDESTRIANS:
        key = "pedestrians.walking" if p.walking[1] >= p.standing[1] else "pedestrians.standing"
        raise ScenarioError(
            f"{where}.{key}: up to {people} pedestrians in one world; at most "
            f"{MAX_PEDESTRIANS} are supported"
        )
    o = s.obstacles
    if o.boxes[1] + o.pillars[1] + blockade_pillars > MAX_OBSTACLES:
        key = "obstacles.boxes" if o.boxes[1] >= o.pillars[1] else "obstacles.pillars"
        raise ScenarioError(
            f"{where}.{key}: up to {o.boxes[1] + o.pillars[1] + blockade_pillars} obstacles in "
            f"one world; at most {MAX_OBSTACLES} are supported"
        )


def read_robot_lidar_social(
    data: Mapping[str, Any], source: str
) -> tuple[RobotConfig, LidarConfig, SocialForceConfig]:
    """The checked ``[robot]``, ``[lidar]`` and ``[social_force]`` tables of a scenario file
    (``envs/indoor.toml`` and ``envs/findfollow.toml`` share them, keys and checks)."""
    robot = RobotConfig(**_table(f"{source}: [robot]", data.get("robot", {}), _ROBOT, False))
    lidar = LidarConfig(**_table(f"{source}: [lidar]", data.get("lidar", {}), _LIDAR, False))
    if lidar.fov_deg[1] - lidar.fov_deg[0] > 360.0 or lidar.fov_deg[0] == lidar.fov_deg[1]:
        raise ScenarioError(f"{source}: [lidar].fov_deg must span (0, 360] degrees, got {lidar.fov_deg}")
    social = SocialForceConfig(
        **_table(f"{source}: [social_force]", data.get("social_force", {}), _SOCIAL, False)
    )
    return robot, lidar, social


def parse_scenarios(data: Mapping[str, Any], source: str = "<data>") -> ScenarioSet:
    """Validate the parsed TOML ``data`` of a scenario file and build the :class:`ScenarioSet`."""
    check_header(data, source, _TOP, SCHEMA_VERSION, ScenarioError)
    robot, lidar, social = read_robot_lidar_social(data, source)
    rewards = RewardConfig(**_table(f"{source}: [rewards]", data.get("rewards", {}), _REWARDS, False))
    curriculum = read_curriculum(data, source, READER)
    defaults = _check_scenario_table(f"{source}: [defaults]", data.get("defaults", {}))
    tables = data.get("scenarios", {})
    if not isinstance(tables, Mapping) or not tables:
        raise ScenarioError(f"{source}: expected at least one [scenarios.<name>] table")
    scenarios: dict[str, Scenario] = {}
    for name, table in tables.items():
        where = f"{source}: [scenarios.{name}]"
        scenarios[name] = _build_scenario(where, name, defaults, _check_scenario_table(where, table))
    return ScenarioSet(
        scenarios=scenarios,
        robot=robot,
        lidar=lidar,
        rewards=rewards,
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
    """Load a scenario file (default: the packaged ``envs/indoor.toml``).

    ``path`` may be a file path, the name of a packaged file (``"indoor"``), or an already built
    :class:`ScenarioSet`, which is returned as is. Files are parsed once and cached by path and
    modification time, so many envs share one parsed copy.
    """
    if isinstance(path, ScenarioSet):
        return path
    resolved = resolve_scenario_file(path, DEFAULT_SCENARIO_FILE)
    return _load_cached(str(resolved), resolved.stat().st_mtime_ns)
