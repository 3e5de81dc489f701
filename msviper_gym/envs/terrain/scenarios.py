"""Load and validate the scenario file of the terrain env (``envs/terrain.toml``).

Every constant of ``MSViper/Terrain-v0`` is data in that file: the Husky's drive limits, the
physics steps, the height scan, the termination thresholds, the rewards, the curriculum and one
table per scenario (the heightfield's size, cell and features, the goal distances). The file is
parsed once into frozen dataclasses; every key is checked, and a mistake is one line naming the
file, the key, what was found and what was expected (with the nearest valid name for a typo),
raised when the file is loaded, before any episode runs.

Feasibility is checked too: a heightfield feature smaller than one cell cannot be represented
(the grid is too coarse for it), a cell longer than the Husky's wheel diameter gives facets the
wheels cannot ride over smoothly, and a goal distance that does not fit inside the terrain (minus
its border) means the goal cannot be placed.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from functools import lru_cache
from pathlib import Path
from typing import Any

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

__all__ = [
    "DEFAULT_SCENARIO_FILE",
    "HeightScanConfig",
    "MoundConfig",
    "PhysicsConfig",
    "RewardConfig",
    "RobotConfig",
    "RoughConfig",
    "RutConfig",
    "Scenario",
    "ScenarioSet",
    "SlopeConfig",
    "TerminationConfig",
    "TerrainConfig",
    "TerrainScenarioError",
    "UnknownScenarioError",
    "load_scenarios",
    "parse_scenarios",
]

SCHEMA_VERSION = 1
#: The file a :class:`~msviper_gym.envs.terrain.TerrainEnv` built directly reads; ``gym.make``
#: passes the ``scenario_file`` that ``registry.toml`` names.
DEFAULT_SCENARIO_FILE = "terrain.toml"


class TerrainScenarioError(MsviperError, ValueError):
    """A terrain scenario file (or a scenario given in code) is malformed or infeasible."""


# ---------------------------------------------------------------------------------------------
# Value checkers (shared by the families; see :mod:`msviper_gym.envs._scenario_file`): each takes
# (where, value) and returns the normalised value or raises :class:`TerrainScenarioError`.

#: The value checkers of this file, raising TerrainScenarioError.
READER = ValueReader(TerrainScenarioError)
_float = READER.float_
_int = READER.int_
_range = READER.range_
_count = READER.count
_str = READER.str_
_choice = READER.choice


def _positive(high: float | None = None) -> Checker:
    return READER.float_(0.0, high, strict=True)


def _edges(where: str, value: Any) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) < 2:
        raise TerrainScenarioError(f"{where}: expected a list of at least 2 ring edges (m), got {value!r}")
    edges = tuple(_float(0.0)(f"{where}[{i}]", v) for i, v in enumerate(value))
    if any(b <= a for a, b in itertools.pairwise(edges)):
        raise TerrainScenarioError(f"{where}: ring edges must be strictly increasing, got {list(edges)}")
    return edges


# ---------------------------------------------------------------------------------------------
# The configuration records (defaults = the packaged file's values).


@dataclass(frozen=True)
class RobotConfig:
    """The Husky and its differential drive.

    An action's (linear, angular) fractions scale ``max_linear`` (m/s) and ``max_angular``
    (rad/s); the commanded (v, ω) becomes wheel speeds ``(v ∓ skid · ω · track / 2) / radius``
    (left, right), each wheel's velocity motor limited to ``max_wheel_torque``. While the
    command turns, a wheel's grip along its axle is ``axle_friction`` × ``friction``
    (anisotropic friction), so that the skid-steer turns by scrubbing sideways as the real one
    does; driving straight or stopped, it grips fully (and does not slide down a side slope).
    """

    urdf: str = "husky/husky.urdf"
    wheel_collision: str = "sphere"
    max_linear: float = 1.0
    max_angular: float = 1.0
    wheel_radius: float = 0.17775
    track: float = 0.5708
    skid: float = 1.35
    max_wheel_torque: float = 40.0
    friction: float = 1.0
    axle_friction: float = 0.1
    spawn_clearance: float = 0.05


@dataclass(frozen=True)
class PhysicsConfig:
    """Bullet's time steps and solver, and the limits beyond which the physics counts as broken."""

    control_dt: float = 0.1
    physics_dt: float = 0.025
    solver_iterations: int = 10
    gravity: float = 9.81
    settle_time: float = 0.5
    max_speed: float = 20.0
    max_rate: float = 50.0

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return max(1, round(self.control_dt / self.physics_dt))


@dataclass(frozen=True)
class HeightScanConfig:
    """The local elevation grid: one downward ray per cell centre of a radial grid."""

    ring_edges: tuple[float, ...] = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0)
    n_sectors: int = 10
    fov_deg: Range = (-120.0, 120.0)
    ray_height: float = 5.0
    max_abs: float = 3.0


@dataclass(frozen=True)
class TerminationConfig:
    """When an episode ends early."""

    flip_angle_deg: float = 60.0
    stuck_time: float = 5.0
    stuck_distance: float = 0.2
    border: float = 1.0
    imu_history: int = 4
    gamma: float = 0.9


@dataclass(frozen=True)
class RewardConfig:
    """Reward constants (see the env's docstring)."""

    goal: float = 20.0
    flipped: float = -20.0
    stuck: float = -10.0
    off_terrain: float = -20.0
    physics_fault: float = 0.0
    progress: float = 1.0
    vibration: float = 0.0
    step: float = -0.01


@dataclass(frozen=True)
class TerrainConfig:
    """The square heightfield: side ``size`` (m) in cells of ``cell`` (m); a flat pad of radius
    ``start_pad`` (m) around the start, blended into the terrain over ``pad_blend`` (m)."""

    size: float = 24.0
    cell: float = 0.25
    start_pad: float = 1.0
    pad_blend: float = 1.0

    @property
    def n(self) -> int:
        """Vertices per side."""
        return round(self.size / self.cell) + 1


@dataclass(frozen=True)
class SlopeConfig:
    """A plane inclined by ``grade_deg`` in a random direction plus a smooth undulation of
    standard deviation ``undulation`` (m) and correlation length ``scale`` (m)."""

    grade_deg: Range = (0.0, 0.0)
    undulation: float = 0.0
    scale: float = 6.0


@dataclass(frozen=True)
class MoundConfig:
    """Gaussian mounds (negative heights are hollows), kept ``clearance`` (m) from the start."""

    count: Count = (0, 0)
    height: Range = (0.05, 0.2)
    radius: Range = (0.5, 1.5)
    hollows: float = 0.0
    clearance: float = 1.5


@dataclass(frozen=True)
class RutConfig:
    """Straight grooves of Gaussian cross-section across the terrain, in pairs ``spacing`` (m)
    apart (a wheel-track pair; ``spacing = 0`` for single grooves)."""

    count: Count = (0, 0)
    depth: Range = (0.03, 0.08)
    width: Range = (0.2, 0.4)
    spacing: float = 0.6


@dataclass(frozen=True)
class RoughConfig:
    """Rough ground: smoothed noise of standard deviation ``amplitude`` (m) and correlation
    length ``scale`` (m), in ``patches`` discs of ``patch_radius`` (m); ``patches = 0`` covers
    the whole terrain."""

    amplitude: float = 0.0
    scale: float = 0.5
    patches: Count = (0, 0)
    patch_radius: Range = (1.5, 3.0)


@dataclass(frozen=True)
class Scenario:
    """One stage of the terrain env: how to draw a heightfield and a goal, and the time limit."""

    name: str
    description: str = ""
    time_limit: float = 60.0
    goal_distance: Range = (4.0, 8.0)
    goal_radius: float = 0.5
    heading_noise: float = 0.5
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    slope: SlopeConfig = field(default_factory=SlopeConfig)
    mounds: MoundConfig = field(default_factory=MoundConfig)
    ruts: RutConfig = field(default_factory=RutConfig)
    rough: RoughConfig = field(default_factory=RoughConfig)

    def max_steps(self, dt: float) -> int:
        """The time limit in control steps."""
        return max(1, round(self.time_limit / dt))


@dataclass(frozen=True)
class ScenarioSet(ScenarioSetChecks):
    """A parsed terrain scenario file: shared settings, the scenarios and the curriculum."""

    scenarios: Mapping[str, Scenario]
    robot: RobotConfig = field(default_factory=RobotConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    height_scan: HeightScanConfig = field(default_factory=HeightScanConfig)
    termination: TerminationConfig = field(default_factory=TerminationConfig)
    rewards: RewardConfig = field(default_factory=RewardConfig)
    curriculum: tuple[str, ...] = ()
    stress: tuple[str, ...] = ()
    timesteps: tuple[int, ...] = ()
    source: str = "<code>"

    def __post_init__(self) -> None:
        self.check_scenarios(
            TerrainScenarioError,
            each=lambda key, scenario: _check_feasible(f"{self.source}: [scenarios.{key}]", scenario, self),
        )
        _check_shared(self)

    def get(self, name: str) -> Scenario:
        """The scenario called ``name``; an unknown name raises :class:`UnknownScenarioError`."""
        return super().get(name)

    def max_episode_steps(self) -> int:
        """The longest time limit of any scenario, in control steps."""
        return max(s.max_steps(self.physics.control_dt) for s in self.scenarios.values())

    def max_goal_distance(self) -> float:
        """An upper bound on the robot-goal distance in any scenario (the terrain's diagonal)."""
        return max(math.sqrt(2.0) * s.terrain.size for s in self.scenarios.values())


# ---------------------------------------------------------------------------------------------
# Feasibility.

#: Vertices per side of a heightfield: at least this many ...
MIN_VERTICES = 33
#: ... and at most this many (Bullet builds the shape from a flat list of heights).
MAX_VERTICES = 1025


def _check_feasible(where: str, s: Scenario, shared: ScenarioSet) -> None:
    """Catch settings that cannot give a drivable world, before any episode runs."""
    t = s.terrain
    wheel_diameter = 2.0 * shared.robot.wheel_radius
    if t.cell > wheel_diameter:
        raise TerrainScenarioError(
            f"{where}.terrain.cell: {t.cell} m is too coarse to drive on; the heightfield's facets "
            f"must be at most the wheel diameter, {wheel_diameter:.4g} m"
        )
    if not MIN_VERTICES <= t.n <= MAX_VERTICES:
        raise TerrainScenarioError(
            f"{where}.terrain.size: {t.size} m in cells of {t.cell} m gives {t.n} vertices per side; "
            f"expected {MIN_VERTICES} to {MAX_VERTICES}"
        )
    # A feature narrower than one cell cannot be represented by the grid.
    features = [("ruts.width", s.ruts.width[0], s.ruts.count[1] > 0),
                ("mounds.radius", s.mounds.radius[0], s.mounds.count[1] > 0),
                ("rough.scale", s.rough.scale, s.rough.amplitude > 0),
                ("slope.scale", s.slope.scale, s.slope.undulation > 0)]
    for key, size, used in features:
        if used and size < t.cell:
            raise TerrainScenarioError(
                f"{where}.{key}: {size} m is finer than the grid can show; a grid of "
                f"terrain.cell = {t.cell} m needs features of at least one cell"
            )
    reach = t.size / 2.0 - shared.termination.border - s.goal_radius
    if s.goal_distance[1] > reach:
        raise TerrainScenarioError(
            f"{where}.goal_distance: the goal cannot be placed; {s.goal_distance[1]} m from the "
            f"start leaves the {t.size} m terrain (at most {reach:.4g} m: half the side minus "
            f"termination.border and goal_radius)"
        )
    if s.goal_distance[0] <= s.goal_radius:
        raise TerrainScenarioError(
            f"{where}.goal_distance: low end {s.goal_distance[0]} m is inside goal_radius "
            f"{s.goal_radius} m (the episode would start at the goal)"
        )


def _check_shared(s: ScenarioSet) -> None:
    p = s.physics
    if p.physics_dt > p.control_dt:
        raise TerrainScenarioError(
            f"{s.source}: [physics].physics_dt {p.physics_dt} s exceeds control_dt {p.control_dt} s"
        )
    if abs(p.substeps * p.physics_dt - p.control_dt) > 1e-9:
        raise TerrainScenarioError(
            f"{s.source}: [physics].control_dt {p.control_dt} s is not a whole number of "
            f"physics_dt {p.physics_dt} s steps"
        )
    h = s.height_scan
    if h.fov_deg[0] >= h.fov_deg[1] or h.fov_deg[1] - h.fov_deg[0] > 360.0:
        raise TerrainScenarioError(f"{s.source}: [height_scan].fov_deg must span (0, 360] degrees, got {list(h.fov_deg)}")


# ---------------------------------------------------------------------------------------------
# Parsing.

_SHARED: dict[str, tuple[type, dict[str, Checker]]] = {
    "robot": (RobotConfig, {
        "urdf": _str, "wheel_collision": _choice("sphere", "cylinder"), "max_linear": _positive(), "max_angular": _positive(),
        "wheel_radius": _positive(), "track": _positive(), "skid": _positive(),
        "max_wheel_torque": _positive(), "friction": _positive(), "axle_friction": _positive(1.0), "spawn_clearance": _float(0.0),
    }),
    "physics": (PhysicsConfig, {
        "control_dt": _positive(), "physics_dt": _positive(), "solver_iterations": _int(1),
        "gravity": _positive(), "settle_time": _float(0.0), "max_speed": _positive(),
        "max_rate": _positive(),
    }),
    "height_scan": (HeightScanConfig, {
        "ring_edges": _edges, "n_sectors": _int(1), "fov_deg": _range(-360.0, 360.0),
        "ray_height": _positive(), "max_abs": _positive(),
    }),
    "termination": (TerminationConfig, {
        "flip_angle_deg": _positive(180.0), "stuck_time": _positive(), "stuck_distance": _float(0.0),
        "border": _float(0.0), "imu_history": _int(1), "gamma": _float(0.0, 1.0),
    }),
    "rewards": (RewardConfig, {name.name: _float() for name in fields(RewardConfig)}),
}

_SCENARIO_SCALARS: dict[str, Checker] = {
    "description": _str,
    "time_limit": _positive(),
    "goal_distance": _range(0.0),
    "goal_radius": _positive(),
    "heading_noise": _float(0.0, math.pi),
}
_SCENARIO_TABLES: dict[str, tuple[type, dict[str, Checker]]] = {
    "terrain": (TerrainConfig, {"size": _positive(), "cell": _positive(), "start_pad": _float(0.0),
                                "pad_blend": _positive()}),
    "slope": (SlopeConfig, {"grade_deg": _range(0.0, 45.0), "undulation": _float(0.0), "scale": _positive()}),
    "mounds": (MoundConfig, {"count": _count, "height": _range(0.0), "radius": _range(0.0),
                             "hollows": _float(0.0, 1.0), "clearance": _float(0.0)}),
    "ruts": (RutConfig, {"count": _count, "depth": _range(0.0), "width": _range(0.0), "spacing": _float(0.0)}),
    "rough": (RoughConfig, {"amplitude": _float(0.0), "scale": _positive(), "patches": _count,
                            "patch_radius": _range(0.0)}),
}
_TOP = ("schema_version", *_SHARED, "curriculum", "defaults", "scenarios")


_SCENARIO_SCHEMAS = {key: schema for key, (_, schema) in _SCENARIO_TABLES.items()}
_SCENARIO_RECORDS = {key: cls for key, (cls, _) in _SCENARIO_TABLES.items()}


def _check_scenario_table(where: str, table: Any) -> dict[str, Any]:
    return READER.scenario_table(where, table, _SCENARIO_SCALARS, _SCENARIO_SCHEMAS)


def _build_scenario(name: str, defaults: dict[str, Any], own: dict[str, Any]) -> Scenario:
    return Scenario(name=name, **merge_scenario(defaults, own, _SCENARIO_SCALARS, _SCENARIO_RECORDS))


def parse_scenarios(data: Mapping[str, Any], source: str = "<data>") -> ScenarioSet:
    """Validate the parsed TOML ``data`` of a terrain scenario file into a :class:`ScenarioSet`."""
    check_header(data, source, _TOP, SCHEMA_VERSION, TerrainScenarioError)
    shared = {
        key: cls(**READER.table(f"{source}: [{key}]", data.get(key, {}), schema))
        for key, (cls, schema) in _SHARED.items()
    }
    curriculum = read_curriculum(data, source, READER)
    defaults = _check_scenario_table(f"{source}: [defaults]", data.get("defaults", {}))
    tables = data.get("scenarios", {})
    if not isinstance(tables, Mapping) or not tables:
        raise TerrainScenarioError(f"{source}: expected at least one [scenarios.<name>] table")
    scenarios = {
        name: _build_scenario(name, defaults, _check_scenario_table(f"{source}: [scenarios.{name}]", table))
        for name, table in tables.items()
    }
    return ScenarioSet(
        scenarios=scenarios,
        curriculum=curriculum.get("order", ()),
        stress=curriculum.get("stress", ()),
        timesteps=curriculum.get("timesteps", ()),
        source=source,
        **shared,
    )


@lru_cache(maxsize=16)
def _load_cached(path: str, mtime_ns: int) -> ScenarioSet:
    return parse_scenarios(read_toml(path, TerrainScenarioError), source=path)


def load_scenarios(path: str | Path | ScenarioSet | None = None) -> ScenarioSet:
    """Load a terrain scenario file (default: the packaged ``envs/terrain.toml``).

    ``path`` may be a file path, the name of a packaged file (``"terrain"``), or a
    :class:`ScenarioSet`, returned as is. Files are parsed once and cached by path and
    modification time.
    """
    if isinstance(path, ScenarioSet):
        return path
    resolved = resolve_scenario_file(path, DEFAULT_SCENARIO_FILE)
    return _load_cached(str(resolved), resolved.stat().st_mtime_ns)
