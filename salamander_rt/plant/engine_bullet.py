"""The plant's body on PyBullet: the twin's body from a URDF, Bullet's own contact, cone and integrator.

The URDF (:func:`salamander_rt.plant.bullet_urdf.build_plant_urdf`) has, per servo, a motor joint
(parent → rotor link, ``continuous``) and a play joint (rotor link → the twin's link, limits
``± backlash / 2``). One ``DIRECT`` client per instance (:class:`BulletClient`), its own
plane, gravity, fixed timestep, Featherstone multibody with the cone friction model.

How each piece of the protocol is realised, and what it costs:

- **drive torque**: ``TORQUE_CONTROL`` on the motor joints (an external joint torque for one step).
  Every joint's default velocity motor is disabled at load (``force = 0``).
- **friction budget**: the motor joint's own velocity motor, ``VELOCITY_CONTROL`` at target 0 with
  ``force = budget``: a constraint row solved with the contacts whose impulse is bounded by
  ``budget · h``, i.e. dry friction that holds below the budget and slips above it. It coexists with
  the torque input (an external torque, applied before the solve).
- **back-EMF damping**: Bullet's ``jointDamping`` is explicit (``−c·q̇`` at the start of the step) and
  the velocity motor is taken by the budget, so the damping is part of the drive torque, with the
  backward-Euler factor of the rotor: ``−b/(1 + h·b/J)·q̇``. For the rotor alone that is exactly
  ``q̇⁺ = q̇/(1 + h·b/J)`` (what MuJoCo's implicit damping gives); with more inertia on the motor side
  (play closed) it is explicit damping of a smaller coefficient, and never reverses the speed in a
  step for any ``h``: unconditionally stable, slightly weaker than implicit when the play is closed.
- **armature**: Bullet has none. The rotor link carries ``armature_kgm2`` about the joint axis and
  :data:`ROTOR_ACROSS_FRACTION` of it across (a needle, set after loading). It acts on the motor side
  exactly as a reflected inertia does, but, being a body, it also rotates with the robot: it adds
  ``J`` to the robot's inertia about every axis parallel to a joint axis (a real rotor, spinning N
  times faster with ``J/N²``, adds ``J/N²``): the protraction and spine rotors to the yaw, the
  elevation rotors to the roll (and to each leg's protraction, as its shoulder turns them).
- **transmitted torque**: Bullet reports no force for its joint limits (the joint feedback of a
  multibody leaves out limit rows), so it is taken from the rotor link's own balance over the step:
  ``J · Δω_axis / h − drive − friction`` (the stops are the only other torque about the rotor's axis;
  ``ω_axis`` is the rotor's world angular velocity about its axis, so the parent's rotation counts).
  Inside the play it is 0 up to the integrator's round-off.
- **spine lock**: a fixed constraint between the two segments' straight pose (the output locked, as
  a mechanical lock), removed on unlock.

Not here: terrain (flat plane only), self-collision (the twin has none either).
"""

from __future__ import annotations

import functools
import os
import tempfile
from typing import Any

import numpy as np
import pybullet  # type: ignore[import-not-found,import-untyped]  # a C extension without stubs
from numpy.typing import NDArray

from salamander_rt.config.calibration import Calibration
from salamander_rt.config.names import LEGS, SPINE_JOINT
from salamander_rt.plant.bullet_urdf import PLAY_SUFFIX, ROTOR_SUFFIX, build_plant_urdf
from salamander_rt.plant.engine import Array
from salamander_rt.plant.engine_mujoco import FEET_CLEARANCE_M, per_joint_array

GRAVITY_M_S2 = 9.81
VELOCITY = pybullet.VELOCITY_CONTROL
TORQUE = pybullet.TORQUE_CONTROL
SOLVER_ITERATIONS = 50
SPINE_LOCK_MAX_FORCE_N = 100.0
"""The lock's force limit (N, N·m): about 25 times the robot's weight, never reached by the servo."""
ROTOR_ACROSS_FRACTION = 1e-3
"""The rotor link's inertia across its axis, as a fraction of the armature, set after loading: a needle.
The URDF has to carry a disc (``J/2`` across: the importer zeroes tensors that break the triangle
inequality), and a disc on each elevation rotor adds ``J/2`` to its leg's protraction inertia, +43 % for
the XL-320 (measured: the friction-budget test's acceleration 0.96 rad/s² against 1.38). ``changeDynamics``
takes the needle, and Bullet integrates it stably (no axial gyroscopic term: the two across are equal)."""
TWIN_GEOM_FRICTION = 1.0
"""MuJoCo's default geom friction, which the twin's shells, servos and links have."""


class BulletClient:
    """pybullet's functions bound to one ``DIRECT`` physics client of our own (what
    ``pybullet_utils.bullet_client`` does, with the id public for the hot path's direct calls)."""

    def __init__(self) -> None:
        self.id: int = pybullet.connect(pybullet.DIRECT)

    def __getattr__(self, name: str) -> Any:
        return functools.partial(getattr(pybullet, name), physicsClientId=self.id)

    def disconnect(self) -> None:
        pybullet.disconnect(physicsClientId=self.id)


def _cross(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


def _rotate(quat_xyzw: tuple[float, ...], vector: tuple[float, float, float]) -> tuple[float, float, float]:
    """``vector`` rotated by the unit quaternion (x, y, z, w): ``v + w·t + u × t`` with ``t = 2 u × v``."""
    u, w = (quat_xyzw[0], quat_xyzw[1], quat_xyzw[2]), quat_xyzw[3]
    c = _cross(u, vector)
    t = (2.0 * c[0], 2.0 * c[1], 2.0 * c[2])
    d = _cross(u, t)
    return vector[0] + w * t[0] + d[0], vector[1] + w * t[1] + d[1], vector[2] + w * t[2] + d[2]


class BulletBody:
    """:class:`~salamander_rt.plant.engine.BodyEngine` on PyBullet (see the module docstring).

    ``armature_kgm2`` must be > 0 on every joint: the rotor link is all the motor side has.
    ``fixed_torso_height_m``: a test stand, the front segment fixed this high, level, heading +x.
    :attr:`client` and :attr:`robot_id` are public for tests.
    """

    def __init__(
        self,
        calibration: Calibration,
        *,
        timestep_s: float,
        floor_friction: float,
        foot_friction: float,
        backlash_rad: NDArray[np.float64] | float,
        armature_kgm2: NDArray[np.float64] | float,
        solver_iterations: int = SOLVER_ITERATIONS,
        fixed_torso_height_m: float | None = None,
        rotor_across_fraction: float = ROTOR_ACROSS_FRACTION,
    ) -> None:
        self.joint_names: tuple[str, ...] = tuple(calibration.robot.joint_names)
        n = len(self.joint_names)
        self.timestep_s = float(timestep_s)
        self.backlash_rad = per_joint_array(backlash_rad, n, "backlash_rad")
        self.armature_kgm2 = per_joint_array(armature_kgm2, n, "armature_kgm2")
        if np.any(self.armature_kgm2 <= 0.0):
            raise ValueError(f"BulletBody needs armature_kgm2 > 0 on every joint, got {self.armature_kgm2}")
        self._client: BulletClient | None = BulletClient()
        p = self._client
        self._cid = p.id
        p.setGravity(0.0, 0.0, -GRAVITY_M_S2)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.timestep_s,
            numSubSteps=0,
            numSolverIterations=solver_iterations,
            enableConeFriction=1,
            deterministicOverlappingPairs=1,
        )
        self._plane = p.createMultiBody(0.0, p.createCollisionShape(pybullet.GEOM_PLANE))
        # Bullet multiplies the two bodies' coefficients: the plane is 1, each link takes what MuJoCo's
        # rule gives its contact with the twin's floor (the foot's own friction; else the larger).
        p.changeDynamics(self._plane, -1, lateralFriction=1.0, restitution=0.0)
        urdf = build_plant_urdf(calibration, backlash_rad=self.backlash_rad, armature_kgm2=self.armature_kgm2)
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as file:
            file.write(urdf)
        try:
            self._robot = p.loadURDF(
                file.name,
                basePosition=(0.0, 0.0, 1.0 if fixed_torso_height_m is None else fixed_torso_height_m),
                useFixedBase=fixed_torso_height_m is not None,
                flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
            )
        finally:
            os.unlink(file.name)
        robot = self._robot
        joints = {p.getJointInfo(robot, i)[1].decode(): i for i in range(p.getNumJoints(robot))}
        links = {p.getJointInfo(robot, i)[12].decode(): i for i in range(p.getNumJoints(robot))}
        self._motor_ids = [joints[name] for name in self.joint_names]
        self._play_ids = [joints[name + PLAY_SUFFIX] for name in self.joint_names]
        self._joint_ids = self._motor_ids + self._play_ids
        """Motor joints then play joints: one ``getJointStates`` call reads both."""
        self._has_play = self.backlash_rad > 0.0
        self._rotor_links = [links[name + ROTOR_SUFFIX] for name in self.joint_names]
        axes = np.array([p.getJointInfo(robot, i)[13] for i in self._motor_ids], dtype=np.float64)
        if not np.allclose(axes, (0.0, 0.0, 1.0), atol=1e-6):
            raise RuntimeError(f"rotor axes are not their inertial frames' z: {axes} (see bullet_urdf)")
        self._feet = [links[f"{leg}_foot"] for leg in LEGS]
        self._rear = links["rear"]
        movable = [i for i in range(p.getNumJoints(robot)) if p.getJointInfo(robot, i)[2] != pybullet.JOINT_FIXED]
        p.setJointMotorControlArray(
            robot,
            movable,
            pybullet.VELOCITY_CONTROL,
            targetVelocities=[0.0] * len(movable),
            forces=[0.0] * len(movable),
        )
        for link in range(-1, p.getNumJoints(robot)):
            friction = foot_friction if link in self._feet else max(TWIN_GEOM_FRICTION, floor_friction)
            p.changeDynamics(
                robot, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0, lateralFriction=friction
            )
        for link, armature in zip(self._rotor_links, self.armature_kgm2, strict=True):
            across = rotor_across_fraction * armature
            p.changeDynamics(robot, link, localInertiaDiagonal=(across, across, armature))
        dynamics = p.getDynamicsInfo(robot, -1)
        self._base_inertial = (dynamics[3], dynamics[4])
        """The base's inertial frame in its link frame: PyBullet places the base by its centre of mass."""
        self._base_inertial_inverse = p.invertTransform(*self._base_inertial)
        self._foot_radius_m = calibration.twin.foot_radius_m
        self._fixed_torso_height_m = fixed_torso_height_m
        ox, oy, oz = calibration.twin.mocap_offset_m
        self._mocap_offset = (float(ox), float(oy), float(oz))
        self._armature = self.armature_kgm2.tolist()
        self._zeros = [0.0] * n
        # The per-step state as tuples and lists of floats: nine values each, where numpy's per-call cost
        # outweighs its arithmetic (the same IEEE operations in the same order, so the same numbers).
        self._drive: list[float] = [0.0] * n
        self._friction_applied: tuple[float, ...] = (0.0,) * n
        self._motor_q: tuple[float, ...] = (0.0,) * n
        self._motor_v: tuple[float, ...] = (0.0,) * n
        self._play_q: tuple[float, ...] = (0.0,) * n
        self._play_v: tuple[float, ...] = (0.0,) * n
        self._rotor_omega: list[float] = [0.0] * n
        self._transmitted: list[float] = [0.0] * n
        self._steps = 0
        self._spine_lock: int | None = None
        self._lock_frame = self._straight_spine_frame(np.array([j.rest_rad for j in calibration.robot.joints]))
        self.reset(np.array([j.rest_rad for j in calibration.robot.joints]))

    @property
    def client(self) -> BulletClient:
        if self._client is None:
            raise RuntimeError("BulletBody is closed")
        return self._client

    @property
    def robot_id(self) -> int:
        return int(self._robot)

    @property
    def time_s(self) -> float:
        return self._steps * self.timestep_s

    # -- set-up --------------------------------------------------------------------------------------
    def _straight_spine_frame(self, rest_rad: Array) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """The rear segment's centre-of-mass frame in the front's, spine straight (the lock's frame)."""
        straight = rest_rad.copy()
        straight[self.joint_names.index(SPINE_JOINT)] = 0.0
        self._set_joints(straight)
        p = self.client
        base = p.getBasePositionAndOrientation(self._robot)
        rear = p.getLinkState(self._robot, self._rear, computeForwardKinematics=1)
        inverse = p.invertTransform(*base)
        return p.multiplyTransforms(inverse[0], inverse[1], rear[0], rear[1])  # type: ignore[no-any-return]

    def _set_joints(self, joint_rad: Array) -> None:
        p = self.client
        for i, motor, play in zip(range(len(joint_rad)), self._motor_ids, self._play_ids, strict=True):
            p.resetJointState(self._robot, motor, float(joint_rad[i]), 0.0)
            if self._has_play[i]:
                p.resetJointState(self._robot, play, 0.0, 0.0)

    def reset(self, joint_rad: Array, *, yaw_rad: float = 0.0, xy_m: tuple[float, float] = (0.0, 0.0)) -> None:
        """As :meth:`MuJoCoBody.reset`: play centred, at rest, lowest foot just above the plane, time 0."""
        p = self.client
        orientation = (0.0, 0.0, float(np.sin(yaw_rad / 2)), float(np.cos(yaw_rad / 2)))
        self._set_joints(np.asarray(joint_rad, dtype=np.float64))
        if self._fixed_torso_height_m is not None:  # the test stand: the base is fixed where it was loaded
            self._steps = 0
            self._read()
            self._transmitted = list(self._zeros)
            return
        for height in (1.0, None):
            if height is None:
                feet = p.getLinkStates(self._robot, self._feet, computeForwardKinematics=1)
                lowest = min(state[0][2] for state in feet) - self._foot_radius_m
                height = 1.0 - lowest + FEET_CLEARANCE_M
            com = p.multiplyTransforms((xy_m[0], xy_m[1], height), orientation, *self._base_inertial)
            p.resetBasePositionAndOrientation(self._robot, com[0], com[1])
            p.resetBaseVelocity(self._robot, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self._steps = 0
        self._drive = list(self._zeros)
        self._read()
        self._transmitted = list(self._zeros)

    def set_spine_locked(self, locked: bool) -> None:
        p = self.client
        if locked and self._spine_lock is None:
            position, orientation = self._lock_frame
            self._spine_lock = p.createConstraint(
                self._robot, -1, self._robot, self._rear, pybullet.JOINT_FIXED, (0.0, 0.0, 0.0),
                position, (0.0, 0.0, 0.0), orientation, (0.0, 0.0, 0.0, 1.0),
            )  # fmt: skip
            p.changeConstraint(self._spine_lock, maxForce=SPINE_LOCK_MAX_FORCE_N)
        elif not locked and self._spine_lock is not None:
            p.removeConstraint(self._spine_lock)
            self._spine_lock = None

    # -- the step ------------------------------------------------------------------------------------
    def step(self, drive_nm: Array, damping_nms: Array, friction_nm: Array) -> None:
        """One ``stepSimulation``: the drive and the back-EMF (backward Euler on the rotor) as the motor
        joints' torque, the friction budget as their velocity motors' force bound."""
        h = self.timestep_s
        self._drive = drive = [
            d - b / (1.0 + h * b / j) * w
            for d, b, j, w in zip(drive_nm, damping_nms, self._armature, self._motor_v, strict=True)
        ]
        budget = list(friction_nm)  # the plant's servos pass lists; tests may pass arrays
        cid = self._cid
        pybullet.setJointMotorControlArray(
            self._robot,
            self._motor_ids,
            VELOCITY,
            targetVelocities=self._zeros,
            forces=budget,
            physicsClientId=cid,
        )
        pybullet.setJointMotorControlArray(self._robot, self._motor_ids, TORQUE, forces=drive, physicsClientId=cid)
        pybullet.stepSimulation(physicsClientId=cid)
        self._steps += 1
        omega_before = self._rotor_omega
        self._read()
        # The rotor's balance about its axis over the step: J·Δω/h = drive + friction − (load via the stops).
        # PyBullet leaves a velocity motor's reported torque stale when its force bound is 0: hence the clip.
        self._transmitted = [
            j * (after - before) / h - d - min(max(applied, -f), f)
            for j, after, before, d, applied, f in zip(
                self._armature, self._rotor_omega, omega_before, drive, self._friction_applied, budget, strict=True
            )
        ]

    def _read(self) -> None:
        """Cache the joint states and the rotors' axial speed after a step or a reset (one call each)."""
        cid = self._cid
        n = len(self._motor_ids)
        position, velocity, _, applied = zip(
            *pybullet.getJointStates(self._robot, self._joint_ids, physicsClientId=cid), strict=True
        )
        self._motor_q, self._play_q = position[:n], position[n:]
        self._motor_v, self._play_v = velocity[:n], velocity[n:]
        self._friction_applied = applied[:n]
        rotors = pybullet.getLinkStates(self._robot, self._rotor_links, computeLinkVelocity=1, physicsClientId=cid)
        # The axis is z of each rotor's inertial frame (bullet_urdf builds it so; checked at load), and
        # getLinkStates gives that frame's world orientation (x, y, z, w): its third column, dotted with ω.
        self._rotor_omega = [
            2.0 * (x * z + w * y) * wx + 2.0 * (y * z - w * x) * wy + (1.0 - 2.0 * (x * x + y * y)) * wz
            for (x, y, z, w), (wx, wy, wz) in ((state[1], state[7]) for state in rotors)
        ]

    # -- read-out ------------------------------------------------------------------------------------
    def motor_state(self) -> tuple[Array, Array]:
        return np.array(self._motor_q), np.array(self._motor_v)

    def play_state(self) -> tuple[Array, Array]:
        """Play angle (output − motor, rad) and its speed, new arrays."""
        return np.array(self._play_q), np.array(self._play_v)

    def output_state(self) -> tuple[Array, Array]:
        return np.add(self._motor_q, self._play_q), np.add(self._motor_v, self._play_v)

    def transmitted_torque_nm(self) -> Array:
        """See the module docstring: from the rotor's balance over the last step (N·m)."""
        return np.array(self._transmitted)

    def servo_state(self) -> tuple[list[float], list[float], list[float]]:
        """Output angles, motor-side speeds and transmitted torques, as lists (the plant's per-step read)."""
        output = [q + p for q, p in zip(self._motor_q, self._play_q, strict=True)]
        return output, list(self._motor_v), list(self._transmitted)

    def torso_pose(self) -> tuple[Array, Array]:
        position, (x, y, z, w) = self._front_frame()
        return np.array(position, dtype=np.float64), np.array([w, x, y, z], dtype=np.float64)

    def _front_frame(self) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        """The front segment's link frame in the world: position, quaternion (x, y, z, w)."""
        cid = self._cid
        com = pybullet.getBasePositionAndOrientation(self._robot, physicsClientId=cid)
        frame = pybullet.multiplyTransforms(com[0], com[1], *self._base_inertial_inverse, physicsClientId=cid)
        return frame  # type: ignore[no-any-return]

    def mocap_pose(self) -> tuple[Array, Array]:
        position, orientation = self._front_frame()
        x, y, z, w = orientation
        offset = _rotate(orientation, self._mocap_offset)
        pivot = [position[0] + offset[0], position[1] + offset[1], position[2] + offset[2]]
        return np.array(pivot, dtype=np.float64), np.array([w, x, y, z], dtype=np.float64)

    def foot_contacts(self) -> NDArray[np.bool_]:
        touching = {c[3] for c in self.client.getContactPoints(bodyA=self._robot, bodyB=self._plane)}
        return np.array([foot in touching for foot in self._feet], dtype=bool)

    def close(self) -> None:
        if self._client is not None:
            self._client.disconnect()
            self._client = None
