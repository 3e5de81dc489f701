"""The pybullet world of one terrain env: its own client, the heightfield and the Husky.

Each :class:`HuskyWorld` connects its own Bullet client in ``DIRECT`` mode (no GUI, no X
server) through :class:`pybullet_utils.bullet_client.BulletClient`, so several worlds in one
process never share bodies, settings or time, and closing one leaves the others running.

The heightfield's collision shape is created once per grid size (Bullet builds it slowly) and
its heights are replaced in place every episode. Bullet fixes a heightfield's bounding box at
creation, so the shape is first made with heights spanning ``±HEIGHT_BOUND``; every later
terrain is clipped to that band and then sits at exactly its own heights in world coordinates.

The URDF is loaded with merged fixed links; its wheels collide as spheres of the wheel radius
(see :func:`robot_urdf`; ``[robot].wheel_collision``), or, with ``"cylinder"``, as Bullet's own
implicit cylinders (rather than a convex hull of their mesh: half the cost of a step).
The Husky's collision shapes are in filter group 2 and collide with the terrain only; the
height-scan rays are cast with mask 1, so they pass through the robot and hit only the ground.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pybullet
import pybullet_data
from numpy.typing import NDArray
from pybullet_utils.bullet_client import BulletClient

from msviper_gym.envs.terrain.heightfield import Heightfield
from msviper_gym.envs.terrain.scenarios import PhysicsConfig, RobotConfig
from msviper_gym.errors import MsviperError

__all__ = ["HEIGHT_BOUND", "HuskyState", "HuskyWorld", "PhysicsClosedError", "quiet_c_output", "robot_urdf"]

#: Heights are clipped to ``±HEIGHT_BOUND`` metres (the heightfield's fixed bounding box).
HEIGHT_BOUND = 20.0
#: The Husky's wheel joints, in (left, right, left, right) order.
WHEEL_JOINTS = ("front_left_wheel", "front_right_wheel", "rear_left_wheel", "rear_right_wheel")
_WHEEL_SIDE = np.array([1.0, -1.0, 1.0, -1.0])  # +1 left, -1 right
_TERRAIN_GROUP, _ROBOT_GROUP = 1, 2


@contextmanager
def quiet_c_output() -> Iterator[None]:
    """Silence the C library's writes to file descriptors 1 and 2 for a while."""
    saved: list[tuple[int, int]] = []
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        with open(os.devnull, "wb") as null:
            for fd in (1, 2):
                saved.append((fd, os.dup(fd)))
                os.dup2(null.fileno(), fd)
        yield
    finally:
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)


@lru_cache(maxsize=8)
def robot_urdf(name: str, wheel_collision: str = "sphere") -> str:
    """The path of the robot URDF to load: ``name`` on ``pybullet_data``'s path (or a path).

    With ``wheel_collision="sphere"`` this is a copy (in a per-process temporary folder) whose
    wheel collision cylinders are spheres of the same radius and whose ``<visual>`` meshes are
    dropped (nothing renders them in ``DIRECT`` mode). Bullet's cylinder-triangle contact lets
    a wheel sink up to 8 cm into a heightfield when its axis lies within about 6° of the grid's
    rows or columns; sphere-triangle contact is exact. Masses, inertias, joints and the chassis
    box are the URDF's own. ``"cylinder"`` loads the URDF as it is.
    """
    path = Path(name) if Path(name).is_file() else Path(pybullet_data.getDataPath()) / name
    if not path.is_file():
        raise FileNotFoundError(f"robot URDF {name!r} is neither a file nor in pybullet_data ({path.parent})")
    if wheel_collision == "cylinder":
        return str(path)
    tree = ElementTree.parse(path)
    for link in tree.getroot().iter("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
        if "wheel" not in link.get("name", ""):
            continue
        for geometry in link.findall("collision/geometry"):
            cylinder = geometry.find("cylinder")
            if cylinder is not None:
                geometry.remove(cylinder)
                ElementTree.SubElement(geometry, "sphere", radius=cylinder.get("radius", "0.17775"))
    folder = Path(tempfile.mkdtemp(prefix="msviper-terrain-"))
    out = folder / f"{path.stem}-sphere-wheels.urdf"
    tree.write(out)
    return str(out)


class PhysicsClosedError(MsviperError, RuntimeError):
    """A :class:`HuskyWorld` used after :meth:`HuskyWorld.close`."""


@dataclass(frozen=True)
class HuskyState:
    """The Husky's base state after a control step (world frame unless noted)."""

    position: NDArray[np.float64]  # (3,) m
    roll: float  # rad
    pitch: float  # rad
    yaw: float  # rad
    linear_velocity: NDArray[np.float64]  # (3,) m/s
    body_rates: NDArray[np.float64]  # (3,) rad/s about the body's x (roll), y (pitch), z (yaw)
    up_z: float  # z component of the body's up axis (1 upright, < 0 upside down)

    @property
    def forward_speed(self) -> float:
        """Speed along the body's heading projected on the ground plane (m/s)."""
        return float(self.linear_velocity[0] * math.cos(self.yaw) + self.linear_velocity[1] * math.sin(self.yaw))

    def is_finite(self) -> bool:
        """False when any quantity is NaN or infinite (a sum of them is then not finite)."""
        total = float(self.position.sum() + self.linear_velocity.sum() + self.body_rates.sum())
        return math.isfinite(total + self.roll + self.pitch + self.yaw + self.up_z)


class HuskyWorld:
    """A Husky on a heightfield in a private pybullet ``DIRECT`` client.

    Parameters
    ----------
    robot, physics:
        The ``[robot]`` and ``[physics]`` tables of the scenario file.
    """

    def __init__(self, robot: RobotConfig, physics: PhysicsConfig) -> None:
        self.robot_config = robot
        self.physics_config = physics
        with quiet_c_output():  # connecting prints 'argv[0]=' on stdout
            self._client: BulletClient | None = BulletClient(connection_mode=pybullet.DIRECT)
        c = self._client
        self._id = c._client  # the hot calls below go to pybullet with this id directly
        self._command: tuple[float, float] | None = None
        c.setAdditionalSearchPath(pybullet_data.getDataPath())
        c.setGravity(0.0, 0.0, -physics.gravity)
        c.setPhysicsEngineParameter(
            fixedTimeStep=physics.physics_dt,
            numSolverIterations=physics.solver_iterations,
            numSubSteps=0,
            deterministicOverlappingPairs=1,
        )
        with quiet_c_output():  # Bullet's URDF importer prints its link merging and warnings
            self.robot = c.loadURDF(
                robot_urdf(robot.urdf, robot.wheel_collision), [0.0, 0.0, 1.0],
                flags=pybullet.URDF_MERGE_FIXED_LINKS | pybullet.URDF_USE_IMPLICIT_CYLINDER,
            )
        names = {c.getJointInfo(self.robot, j)[1].decode(): j for j in range(c.getNumJoints(self.robot))}
        self.wheels = [names[name] for name in WHEEL_JOINTS]
        for link in range(-1, c.getNumJoints(self.robot)):
            c.setCollisionFilterGroupMask(self.robot, link, _ROBOT_GROUP, _TERRAIN_GROUP)
        for j in self.wheels:
            c.changeDynamics(self.robot, j, lateralFriction=robot.friction)
        self._turning = False
        # how far the wheels reach below the base frame (the base origin's height at rest)
        # (the base position pybullet reports is the base's centre of mass)
        lowest = min(
            c.getLinkState(self.robot, j, computeForwardKinematics=True)[4][2] for j in self.wheels
        ) - robot.wheel_radius
        self.ground_offset = c.getBasePositionAndOrientation(self.robot)[0][2] - lowest
        self._terrain: int | None = None
        self._shape: int | None = None
        self._shape_n = -1
        self.heightfield: Heightfield | None = None
        self._rays = np.empty((0, 3), dtype=np.float64)

    # ------------------------------------------------------------------ lifecycle
    @property
    def client(self) -> BulletClient:
        """The Bullet client (raises :class:`PhysicsClosedError` once closed)."""
        if self._client is None:
            raise PhysicsClosedError("this terrain world is closed; make a new env")
        return self._client

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._client is None

    def close(self) -> None:
        """Disconnect the client (idempotent)."""
        if self._client is not None:
            with suppress(pybullet.error):  # already gone (e.g. the process is shutting down)
                self._client.disconnect()
            self._client = None

    # ------------------------------------------------------------------ episode set-up
    def set_terrain(self, heightfield: Heightfield) -> None:
        """Make ``heightfield`` the ground (its heights clipped to ``±HEIGHT_BOUND``)."""
        c = self.client
        heights = np.clip(heightfield.heights, -HEIGHT_BOUND + 0.01, HEIGHT_BOUND - 0.01).astype(np.float32)
        n, cell = heightfield.n, heightfield.cell
        scale = [cell, cell, 1.0]
        if self._shape is None or self._shape_n != n or self.heightfield is None or self.heightfield.cell != cell:
            if self._terrain is not None:
                c.removeBody(self._terrain)
            # created with a ±HEIGHT_BOUND span, so that its bounding box holds every terrain
            init = np.zeros((n, n), dtype=np.float32)
            init[0, 0], init[-1, -1] = -HEIGHT_BOUND, HEIGHT_BOUND
            self._shape = c.createCollisionShape(
                pybullet.GEOM_HEIGHTFIELD, meshScale=scale, heightfieldData=init.ravel(),
                numHeightfieldRows=n, numHeightfieldColumns=n,
            )
            self._terrain = c.createMultiBody(0, self._shape, basePosition=[0.0, 0.0, 0.0])
            c.setCollisionFilterGroupMask(self._terrain, -1, _TERRAIN_GROUP, _TERRAIN_GROUP | _ROBOT_GROUP)
            c.changeDynamics(self._terrain, -1, lateralFriction=self.robot_config.friction)
            self._shape_n = n
        c.createCollisionShape(
            pybullet.GEOM_HEIGHTFIELD, meshScale=scale, heightfieldData=heights.ravel(),
            numHeightfieldRows=n, numHeightfieldColumns=n, replaceHeightfieldIndex=self._shape,
        )
        self.heightfield = Heightfield(heights, cell)

    def place_robot(self, x: float, y: float, yaw: float) -> None:
        """Drop the Husky ``spawn_clearance`` above the ground at ``(x, y)`` facing ``yaw`` (its
        wheels' lowest point, measured from the URDF, that far up) and let it settle."""
        c = self.client
        assert self.heightfield is not None, "set_terrain() first"
        # re-adding the robot's collision objects drops its contact manifolds (and their
        # warm-start impulses), so that an episode does not depend on the one before it
        for link in range(-1, c.getNumJoints(self.robot)):
            c.setCollisionFilterGroupMask(self.robot, link, 0, 0)
            c.setCollisionFilterGroupMask(self.robot, link, _ROBOT_GROUP, _TERRAIN_GROUP)
        z = self.heightfield.height_at(x, y) + self.ground_offset + self.robot_config.spawn_clearance
        c.resetBasePositionAndOrientation(self.robot, [x, y, z], c.getQuaternionFromEuler([0.0, 0.0, yaw]))
        c.resetBaseVelocity(self.robot, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        for j in self.wheels:
            c.resetJointState(self.robot, j, 0.0, 0.0)
        self._command = None
        self.drive(0.0, 0.0)
        for _ in range(round(self.physics_config.settle_time / self.physics_config.physics_dt)):
            c.stepSimulation()

    # ------------------------------------------------------------------ stepping
    def drive(self, linear: float, angular: float) -> None:
        """Command (v, ω): wheel speeds ``(v ∓ skid · ω · track / 2) / radius`` (left, right);
        while ``ω ≠ 0`` the wheels grip along their axles with ``axle_friction`` × friction."""
        r = self.robot_config
        if self._client is None:
            raise PhysicsClosedError("this terrain world is closed; make a new env")
        turning = angular != 0.0
        if turning != self._turning:
            # a turning skid-steer's tyres scrub sideways: less grip along the axle (the wheel
            # frame's y axis) while the command turns, full grip when it drives straight or stops
            axle = r.axle_friction if turning else 1.0
            for j in self.wheels:
                pybullet.changeDynamics(self.robot, j, anisotropicFriction=[1.0, axle, 1.0],
                                        physicsClientId=self._id)
            self._turning = turning
        if (linear, angular) == self._command:
            return  # the velocity motors keep their targets
        speeds = (linear - _WHEEL_SIDE * (r.skid * angular * r.track / 2.0)) / r.wheel_radius
        pybullet.setJointMotorControlArray(
            self.robot, self.wheels, pybullet.VELOCITY_CONTROL,
            targetVelocities=speeds.tolist(), forces=[r.max_wheel_torque] * 4,
            physicsClientId=self._id,
        )
        self._command = (linear, angular)

    def step(self, substeps: int) -> None:
        """Advance the physics by ``substeps`` fixed steps."""
        cid = self._id
        if self._client is None:
            raise PhysicsClosedError("this terrain world is closed; make a new env")
        for _ in range(substeps):
            pybullet.stepSimulation(physicsClientId=cid)

    def state(self) -> HuskyState:
        """Read the Husky's base pose and velocities."""
        if self._client is None:
            raise PhysicsClosedError("this terrain world is closed; make a new env")
        cid = self._id
        pos, orn = pybullet.getBasePositionAndOrientation(self.robot, physicsClientId=cid)
        lin, ang = pybullet.getBaseVelocity(self.robot, physicsClientId=cid)
        rot = np.asarray(pybullet.getMatrixFromQuaternion(orn), dtype=np.float64).reshape(3, 3)
        roll, pitch, yaw = pybullet.getEulerFromQuaternion(orn)
        return HuskyState(
            position=np.asarray(pos, dtype=np.float64),
            roll=float(roll),
            pitch=float(pitch),
            yaw=float(yaw),
            linear_velocity=np.asarray(lin, dtype=np.float64),
            body_rates=rot.T @ np.asarray(ang, dtype=np.float64),
            up_z=float(rot[2, 2]),
        )

    def ray_heights(self, xy: NDArray[np.float64], top: float, bottom: float) -> NDArray[np.float64]:
        """Ground height under each point ``xy[k] = (x, y)`` by one batched downward ray cast
        from ``top`` to ``bottom`` (m) that sees only the terrain; ``nan`` where a ray hits
        nothing (off the terrain)."""
        if self._client is None:
            raise PhysicsClosedError("this terrain world is closed; make a new env")
        rays = self._rays
        if rays.shape[0] != len(xy):  # one (k, 3) buffer, reused while k stays the same
            rays = self._rays = np.empty((len(xy), 3), dtype=np.float64)
        rays[:, :2] = xy
        rays[:, 2] = top
        starts = rays.tolist()
        rays[:, 2] = bottom
        hits = pybullet.rayTestBatch(starts, rays.tolist(), collisionFilterMask=_TERRAIN_GROUP,
                                     physicsClientId=self._id)
        nan = math.nan
        return np.array([h[3][2] if h[0] >= 0 else nan for h in hits], dtype=np.float64)
