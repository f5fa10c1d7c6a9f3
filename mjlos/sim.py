"""The MuJoCo edge: a dm_control ``Physics`` for one world, velocity actuation and the LOS ray.

``LOSPhysics.from_world(world, fidelity)`` compiles the MJCF of :mod:`mjlos.mjcf`. Velocity
commands are set with :meth:`LOSPhysics.set_command` and held over the control period; the dynamic
fidelity runs the onboard controllers of :mod:`mjlos.vehicles` at every physics substep. All
readouts are named (``uav_position()``, never ``qpos[3]``).
"""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np
from dm_control.mujoco import Physics

from mjlos import mjcf
from mjlos.vehicles import DiffDriveOnboard, QuadrotorOnboard
from mjlos.world import World

__all__ = ["LOSPhysics"]

_SITE = mujoco.mjtObj.mjOBJ_SITE


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class LOSPhysics(Physics):
    """Physics of one UAV–UGV scene with named readouts, velocity commands and ``mj_ray`` LOS."""

    @classmethod
    def from_world(cls, world: World, fidelity: str = "kinematic") -> LOSPhysics:
        xml = mjcf.to_xml(world, fidelity)
        physics = cls.from_xml_string(xml)
        physics._configure(world, fidelity, xml)
        return physics

    def _configure(self, world: World, fidelity: str, xml: str) -> None:
        m = self.model.ptr
        self.world = world
        self.fidelity = fidelity
        self.xml = xml
        self._uav_site = mujoco.mj_name2id(m, _SITE, mjcf.UAV_SITE)
        self._rover_site = mujoco.mj_name2id(m, _SITE, mjcf.ROVER_SITE)
        self._uav_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, mjcf.UAV_BODY)
        self._rover_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, mjcf.ROVER_BODY)
        n = len(world.obstacles)
        first = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, mjcf.obstacle_name(0)) if n else 0
        self._obstacle_geoms = (first, first + n)
        self._ray_groups = np.zeros(6, dtype=np.uint8)
        self._ray_groups[mjcf.OBSTACLE_GROUP] = 1
        self._ray_geom = np.zeros(1, dtype=np.int32)
        self._vel6 = np.zeros(6)
        self._command_u = np.zeros(3)
        self._command_v = np.zeros(2)
        self.physics_time = 0.0
        self.ray_time = 0.0
        self.contact_steps = 0  # substeps with a contact in the last control step
        self.contact_control_steps = 0  # control steps with a contact since the reset
        self.contact_log: list[tuple[float, str, int]] = []  # the first contacts (at most 1000)
        if fidelity == "dynamic":
            self.quad = QuadrotorOnboard()
            self.diff = DiffDriveOnboard()
            self._uav_dof = m.jnt_dofadr[
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "uav/free")
            ]
        self.hover_thrust = QuadrotorOnboard().params.mass * 9.81 / 4.0
        h = world.goal_v[:2] - world.start_v[:2]
        self.start_heading = math.atan2(h[1], h[0]) if np.any(h) else 0.0
        if fidelity == "kinematic":
            yaw_joint = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "rover/yaw")
            self._rover_yaw_adr = m.jnt_qposadr[yaw_joint]

    # --- episode ---------------------------------------------------------------------------
    def reset_to_start(self) -> None:
        """Both vehicles at rest at the world's starts (the model's reference pose)."""
        with self.reset_context():
            self.data.qpos[:] = self.model.qpos0
            self.data.qvel[:] = 0.0
            self.data.ctrl[:] = 0.0
            if self.fidelity == "dynamic":
                self.data.act[:4] = self.hover_thrust  # rotors spinning at hover
                self.data.ctrl[:4] = self.hover_thrust
            else:
                self.data.qpos[self._rover_yaw_adr] = self.start_heading
        self._command_u[:] = 0.0
        self._command_v[:] = 0.0
        self.physics_time = 0.0
        self.ray_time = 0.0
        self.contact_steps = 0
        self.contact_control_steps = 0
        self.contact_log = []

    # --- readouts --------------------------------------------------------------------------
    def uav_position(self) -> np.ndarray:
        return self.data.site_xpos[self._uav_site].copy()

    def rover_position(self) -> np.ndarray:
        """The rover's reference point, on the ground: (x, y, 0)."""
        p = self.data.site_xpos[self._rover_site].copy()
        p[2] = 0.0
        return p

    def _site_velocity(self, site: int) -> np.ndarray:
        mujoco.mj_objectVelocity(self.model.ptr, self.data.ptr, _SITE, site, self._vel6, 0)
        return self._vel6[3:].copy()

    def uav_velocity(self) -> np.ndarray:
        return self._site_velocity(self._uav_site)

    def rover_velocity(self) -> np.ndarray:
        v = self._site_velocity(self._rover_site)
        v[2] = 0.0
        return v

    def rover_yaw(self) -> float:
        r = self.data.xmat[self._rover_body]
        return math.atan2(r[3], r[0])

    def uav_tilt(self) -> float:
        """Angle between the UAV's body z axis and the vertical [rad]."""
        return math.acos(min(1.0, max(-1.0, float(self.data.xmat[self._uav_body][8]))))

    def los_ray(self) -> tuple[bool, float]:
        """One ``mj_ray`` from the UAV to the rover's ground point against the obstacle group only.

        Returns ``(clear, fraction)``: ``fraction`` ∈ [0, 1] of the segment at the first hit, or
        −1 when nothing is hit. Vehicle geoms are outside the obstacle group, so they never block.
        """
        t0 = time.perf_counter()
        a = self.data.site_xpos[self._uav_site]
        b = self.rover_position()
        x = mujoco.mj_ray(
            self.model.ptr, self.data.ptr, a, b - a, self._ray_groups, 1, -1, self._ray_geom
        )
        self.ray_time += time.perf_counter() - t0
        return not (0.0 <= x <= 1.0), x

    def _touches_obstacle(self) -> bool:
        lo, hi = self._obstacle_geoms
        c = self.data.contact
        g1, g2 = c.geom1, c.geom2
        return bool(np.any(((g1 >= lo) & (g1 < hi)) | ((g2 >= lo) & (g2 < hi))))

    def obstacle_contacts(self) -> list[tuple[str, int]]:
        """Active contacts between a vehicle and an obstacle: ``[("uav" | "rover", obstacle index)]``."""
        lo, hi = self._obstacle_geoms
        out = []
        d = self.data
        body = self.model.geom_bodyid
        root = self.model.body_rootid
        for i in range(d.ncon):
            g1, g2 = d.contact.geom1[i], d.contact.geom2[i]
            for og, vg in ((g1, g2), (g2, g1)):
                if lo <= og < hi:
                    r = root[body[vg]]
                    who = (
                        "uav" if r == self._uav_body else "rover" if r == self._rover_body else None
                    )
                    if who is not None:
                        out.append((who, int(og - lo)))
        return out

    # --- actuation -------------------------------------------------------------------------
    def set_command(self, v_u: np.ndarray, v_v: np.ndarray) -> None:
        """Hold these velocity commands (UAV (3,), rover planar (≥ 2,)) until the next call."""
        self._command_u[:] = v_u[:3]
        self._command_v[:] = v_v[:2]
        if self.fidelity == "kinematic":
            c = self.data.ctrl
            c[0:3] = self._command_u
            c[3:5] = self._command_v
            speed = math.hypot(*self._command_v)
            heading_err = _wrap(
                math.atan2(self._command_v[1], self._command_v[0]) - self.rover_yaw()
            )
            c[5] = max(-6.0, min(6.0, 4.0 * heading_err)) if speed > 0.05 else 0.0

    def _onboard(self) -> None:
        d = self.data
        rot = d.xmat[self._uav_body].reshape(3, 3)
        dof = self._uav_dof
        d.ctrl[0:4] = self.quad.thrusts(
            self._command_u, d.qvel[dof : dof + 3], rot, d.qvel[dof + 3 : dof + 6]
        )
        d.ctrl[4:6] = self.diff.wheel_speeds(self._command_v, self.rover_yaw())

    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` physics steps; count the substeps with a vehicle–obstacle contact.

        Keeps dm_control's contract (``mj_step1`` has run for the current state): each substep is
        ``mj_step2`` then ``mj_step1``, so positions and contacts are current after every one.
        """
        t0 = time.perf_counter()
        m, d = self.model.ptr, self.data.ptr
        self.contact_steps = 0
        dynamic = self.fidelity == "dynamic"
        with self.check_invalid_state():
            for _ in range(nstep):
                if dynamic:
                    self._onboard()
                mujoco.mj_step2(m, d)
                mujoco.mj_step1(m, d)
                if d.ncon and self._touches_obstacle():
                    self.contact_steps += 1
                    if len(self.contact_log) < 1000:
                        self.contact_log.extend(
                            (float(d.time), who, i) for who, i in self.obstacle_contacts()
                        )
        if self.contact_steps:
            self.contact_control_steps += 1
        self.physics_time += time.perf_counter() - t0
