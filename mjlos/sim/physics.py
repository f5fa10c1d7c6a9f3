"""The MuJoCo edge: a dm_control ``Physics`` for one world, velocity actuation and the LOS ray.

``LOSPhysics.from_world(world, fidelity)`` compiles the MJCF of :mod:`mjlos.sim.mjcf`. Velocity
commands are set with :meth:`LOSPhysics.set_command` and held over the control period; the
dynamic fidelity runs the onboard controllers of :mod:`mjlos.sim.vehicles` at every physics substep.
Readouts are named (``uav_position()``, never ``qpos[3]``), actuators and joints are found by
name, and everything that changes is kept in ``mjData`` (the held command and the last step's
contact count live in ``userdata``), so ``copy()`` and pickling keep the whole state; what is
derived from the model is rebuilt in :meth:`LOSPhysics._reload_from_data`.

``render`` draws the task into every frame (:mod:`mjlos.sim.overlay`): the LOS segment coloured
by the ray's verdict (a chain's every link) and markers on the vehicles that stay visible at
range; ``draw_task=False`` renders the bare model.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from dm_control.mujoco import Physics

from mjlos.core.world import PARK, World
from mjlos.sim import gl, mjcf, overlay
from mjlos.sim.vehicles import (
    QUAD_MEMORY,
    ROVER_MEMORY,
    ROVER_WHEELS,
    UAV_ROTORS,
    DiffDriveOnboard,
    QuadrotorGains,
    QuadrotorOnboard,
    RoverGains,
    new_command,
    ramped,
)

__all__ = ["MIN_RAY", "ChainPhysics", "LOSPhysics"]

TASK_LINE_PX = 3.0  # the LOS segment's width in physics.render [px]
TASK_MARKER_PX = 9.0  # the vehicles' markers' diameter [px]

_OBJ = mujoco.mjtObj
_SITE = _OBJ.mjOBJ_SITE
_SITE_TYPE = int(_SITE)  # passed as an int: the binding converts an enum more slowly
# mjData.userdata slots (mjcf.USERDATA of them): the held command [v_u (3), v_v (2)], the
# number of substeps of the last control step with a vehicle-obstacle contact, and the onboard
# controllers' setpoint memories (mjlos.sim.vehicles).
CMD_U, CMD_V, CONTACT_SUBSTEPS = slice(0, 3), slice(3, 5), 5
QUAD_MEM = slice(6, 6 + QUAD_MEMORY)
ROVER_MEM = slice(QUAD_MEM.stop, QUAD_MEM.stop + ROVER_MEMORY)
KINEMATIC_ACTUATORS = ("uav/vx", "uav/vy", "uav/vz", "rover/vx", "rover/vy", "rover/wz")
# m: a shorter ray is not cast but counts as clear. mj_ray aborts the interpreter below its
# mjMINVAL (1e-15); a segment this short has no room for an obstacle between its ends.
MIN_RAY = 1e-9


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _ids(model, kind, names) -> np.ndarray:
    out = np.array([mujoco.mj_name2id(model, kind, n) for n in names], dtype=np.int64)
    if (out < 0).any():
        missing = [n for n, i in zip(names, out) if i < 0]
        raise ValueError(f"model: missing {kind.name[6:].lower()} {missing}")
    return out


class LOSPhysics(Physics):
    """Physics of one UAV–UGV scene with named readouts, velocity commands and ``mj_ray`` LOS."""

    # the onboard controllers' gains (dynamic fidelity); a subclass or an instance may set others
    quad_gains = QuadrotorGains()
    rover_gains = RoverGains()

    @classmethod
    def from_world(cls, world: World, fidelity: str = "kinematic") -> LOSPhysics:
        return cls.from_xml_string(mjcf.to_xml(world, fidelity))

    def _make_rendering_contexts(self) -> None:
        # the first render makes the GL context: a backend that cannot is one line, not a trace
        with gl.context_errors():
            super()._make_rendering_contexts()

    def _reload_from_data(self, data) -> None:
        super()._reload_from_data(data)
        m = self.model.ptr
        # the raw mujoco structs: dm_control's wrappers build an array per attribute access
        self._m, self._d = m, self.data.ptr
        # Python ints, as the readouts index with them every step (numpy's cost more)
        self._uav_site, self._rover_site = _ids(m, _SITE, (mjcf.UAV_SITE, mjcf.ROVER_SITE)).tolist()
        self._uav_body, self._rover_body = _ids(
            m, _OBJ.mjOBJ_BODY, (mjcf.UAV_BODY, mjcf.ROVER_BODY)
        ).tolist()
        n = sum(1 for i in range(m.ngeom) if m.geom(i).name.startswith(mjcf.OBSTACLE_PREFIX))
        self._obstacle_geoms = _ids(m, _OBJ.mjOBJ_GEOM, [mjcf.obstacle_name(i) for i in range(n)])
        self._obstacle_of = np.full(m.ngeom, -1, dtype=np.int64)  # geom -> obstacle index
        self._obstacle_of[self._obstacle_geoms] = np.arange(n)
        self._mocap = {  # obstacle index -> mocap slot, for those that appear or move
            i: int(m.body_mocapid[m.geom_bodyid[g]])
            for i, g in enumerate(self._obstacle_geoms)
            if m.body_mocapid[m.geom_bodyid[g]] >= 0
        }
        self._ray_groups = np.zeros(6, dtype=np.uint8)
        self._ray_groups[mjcf.OBSTACLE_GROUP] = 1
        self._ray_geom = np.zeros(1, dtype=np.int32)
        self._ray_vec = np.zeros(3)
        self._vel6 = np.zeros(6)
        self._start_key = _ids(m, _OBJ.mjOBJ_KEY, (mjcf.START_KEY,))[0]
        self.fidelity = (
            "dynamic" if mujoco.mj_name2id(m, _OBJ.mjOBJ_JOINT, "uav/free") >= 0 else "kinematic"
        )
        if self.fidelity == "dynamic":
            self.set_gains(self.quad_gains, self.rover_gains)
            self._rotors = _ids(m, _OBJ.mjOBJ_ACTUATOR, UAV_ROTORS)
            self._wheels = _ids(m, _OBJ.mjOBJ_ACTUATOR, ROVER_WHEELS)
            self._uav_dof = int(m.jnt_dofadr[_ids(m, _OBJ.mjOBJ_JOINT, ("uav/free",))[0]])
            self._thrusts = np.empty(4)
        else:  # Python ints: indexing ctrl with them is the cheapest
            self._act = _ids(m, _OBJ.mjOBJ_ACTUATOR, KINEMATIC_ACTUATORS).tolist()

    def set_gains(self, quad: QuadrotorGains, rover: RoverGains) -> None:
        """The onboard controllers' gains (dynamic fidelity): the cascade that follows the
        commands (``vehicles.LEGACY_QUADROTOR`` is the plain P loop of before issue 15)."""
        self.quad_gains, self.rover_gains = quad, rover
        if self.fidelity == "dynamic":
            self.quad = QuadrotorOnboard.from_model(self._m, quad)
            self.diff = DiffDriveOnboard.from_model(self._m, rover)

    def after_reset(self) -> None:
        """``mj_forward`` with the actuators on (dm_control's turns them off): the velocity
        servos' derivatives then enter the next implicit step, and a ``copy()`` steps exactly
        as the original does."""
        self.forward()

    # --- episode ---------------------------------------------------------------------------
    def reset_to_start(self) -> None:
        """Both vehicles at rest at the world's starts: the model's start keyframe."""
        with self.reset_context():
            mujoco.mj_resetDataKeyframe(self.model.ptr, self.data.ptr, self._start_key)

    # --- readouts --------------------------------------------------------------------------
    def uav_position(self) -> np.ndarray:
        return self._d.site_xpos[self._uav_site].copy()

    def rover_position(self) -> np.ndarray:
        """The rover's reference point, on the ground: (x, y, 0)."""
        p = self._d.site_xpos[self._rover_site].copy()
        p[2] = 0.0
        return p

    def _site_velocity(self, site: int) -> np.ndarray:
        mujoco.mj_objectVelocity(self._m, self._d, _SITE_TYPE, site, self._vel6, 0)
        return self._vel6[3:].copy()

    def uav_velocity(self) -> np.ndarray:
        return self._site_velocity(self._uav_site)

    def rover_velocity(self) -> np.ndarray:
        v = self._site_velocity(self._rover_site)
        v[2] = 0.0
        return v

    def rover_yaw(self) -> float:
        r = self._d.xmat[self._rover_body]
        return math.atan2(r[3], r[0])

    def uav_tilt(self) -> float:
        """Angle between the UAV's body z axis and the vertical [rad]."""
        return math.acos(min(1.0, max(-1.0, float(self._d.xmat[self._uav_body][8]))))

    def command(self) -> tuple[np.ndarray, np.ndarray]:
        """The held velocity command ``(v_u (3,), v_v (2,))``."""
        u = self._d.userdata
        return u[CMD_U].copy(), u[CMD_V].copy()

    def ray_fraction(self, a, b) -> float:
        """One ``mj_ray`` from ``a`` towards ``b`` against the obstacle geom group only: the
        fraction of the segment at the first hit, or −1 when nothing is hit. Vehicle geoms are
        outside the group, so they never block. Positions are those of the last ``mj_kinematics``.
        A segment shorter than :data:`MIN_RAY` is not cast (MuJoCo aborts the process on a
        near-zero ray) and counts as clear: −1."""
        a = np.asarray(a, dtype=float)
        vec = np.asarray(b, dtype=float) - a
        return float(self._cast(a, vec, vec @ vec))

    def _cast(self, a, vec, length2: float) -> float:
        """:meth:`ray_fraction`'s ray from ``a`` along ``vec`` (of squared length ``length2``)."""
        if length2 < MIN_RAY * MIN_RAY:
            return -1.0
        return mujoco.mj_ray(self._m, self._d, a, vec, self._ray_groups, 1, -1, self._ray_geom)

    def ray_clear(self, a, b) -> bool:
        """Is the segment ``[a, b]`` free of obstacles, by ``mj_ray``?"""
        x = self.ray_fraction(a, b)
        return not (0.0 <= x <= 1.0)

    def los_ray(self) -> bool:
        """The ray's LOS verdict between the UAV and the rover's ground point (:meth:`ray_clear`
        of the two, without building the arrays: this runs every step)."""
        xs = self._d.site_xpos
        a = xs[self._uav_site]
        ax, ay, az = a.tolist()
        bx, by, _ = xs[self._rover_site].tolist()
        dx, dy, dz = bx - ax, by - ay, 0.0 - az  # to the rover's ground point (z = 0)
        vec = self._ray_vec
        vec[:] = dx, dy, dz
        x = self._cast(a, vec, dx * dx + dy * dy + dz * dz)
        return not (0.0 <= x <= 1.0)

    def render(self, height: int = 240, width: int = 320, camera_id=-1, overlays=(),
               depth: bool = False, segmentation: bool = False, scene_option=None,
               render_flag_overrides=None, scene_callback=None, draw_task: bool = True):  # fmt: skip
        """dm_control's ``Physics.render`` with the task drawn in (:meth:`draw_task`) unless
        ``draw_task=False`` or the image is depth or segmentation; ``scene_callback`` runs after."""

        def draw(physics, scene):
            if draw_task and not (depth or segmentation):
                physics.draw_task(scene, height)
            if scene_callback is not None:
                scene_callback(physics, scene)

        return super().render(height, width, camera_id, overlays, depth, segmentation,
                              scene_option, render_flag_overrides, draw)  # fmt: skip

    def draw_task(self, scene: mujoco.MjvScene, height_px: int = 240) -> None:
        """Append to ``scene`` the LOS segment UAV → rover in the ray's verdict's colour (green
        clear, red blocked) and a marker on each vehicle, sized in pixels for a viewport
        ``height_px`` tall (:mod:`mjlos.sim.overlay`)."""
        x_u, x_v = self.uav_position(), self.rover_position()
        overlay.draw_los(scene, x_u, x_v, self.los_ray(), TASK_LINE_PX, height_px)
        self._draw_markers(scene, [x_u], height_px)

    def _draw_markers(self, scene, uavs, height_px: int) -> None:
        """Markers on the UAVs (the scout last, blue; relays violet) and on the rover."""
        for i, x in enumerate(uavs):
            rgba = overlay.UAV_RGBA if i == len(uavs) - 1 else overlay.RELAY_RGBA
            overlay.draw_marker(scene, x, rgba, TASK_MARKER_PX, height_px)
        x_v = self.rover_position() + np.array([0.0, 0.0, 0.3])
        overlay.draw_marker(scene, x_v, overlay.UGV_RGBA, TASK_MARKER_PX, height_px)

    def contact_substeps(self) -> int:
        """Substeps of the last :meth:`step` with a contact between a vehicle and an obstacle."""
        return int(self._d.userdata[CONTACT_SUBSTEPS])

    def _touches_obstacle(self) -> bool:
        of = self._obstacle_of
        c = self._d.contact
        g1, g2 = c.geom1, c.geom2  # each attribute read builds a view: once, not per contact
        for k in range(self._d.ncon):
            if of[g1[k]] >= 0 or of[g2[k]] >= 0:
                return True
        return False

    def obstacle_contacts(self) -> list[tuple[str, int]]:
        """Active contacts between a vehicle and an obstacle: ``[("uav" | "rover", obstacle index)]``."""
        of = self._obstacle_of
        out = []
        d = self.data
        body = self.model.geom_bodyid
        root = self.model.body_rootid
        for i in range(d.ncon):
            g1, g2 = d.contact.geom1[i], d.contact.geom2[i]
            for og, vg in ((g1, g2), (g2, g1)):
                if of[og] >= 0:
                    r = root[body[vg]]
                    who = (
                        "uav" if r == self._uav_body else "rover" if r == self._rover_body else None
                    )
                    if who is not None:
                        out.append((who, int(of[og])))
        return out

    def set_obstacles(self, scene) -> None:
        """Place the obstacles that appear or move where ``scene`` (a
        :class:`mjlos.core.scenarios.Scene`) has them now: their mocap bodies (an absent one waits
        far away), and the radius an occluder was given when it appeared."""
        m, d = self._m, self._d
        obs = scene.world.obstacles
        for i, slot in self._mocap.items():
            c = scene.centers[i]
            z = obs.centers[i, 2] + 0.5 * obs.heights[i]
            d.mocap_pos[slot] = (c[0], c[1], z) if scene.present[i] else (PARK, PARK, z)
            g = self._obstacle_geoms[i]
            r = scene.radius(i)
            if m.geom_size[g, 0] != r:
                m.geom_size[g, 0] = r
                m.geom_rbound[g] = math.hypot(r, m.geom_size[g, 1])
        mujoco.mj_kinematics(m, d)  # the ray and the next contacts see them there

    # --- actuation -------------------------------------------------------------------------
    def set_command(self, v_u, v_v) -> None:
        """Hold these velocity commands (UAV (3,), rover planar (≥ 2,)) until the next call."""
        u = self._d.userdata
        u[CMD_U] = v_u[:3]
        u[CMD_V] = v_v[:2]
        if self.fidelity == "dynamic":
            new_command(u[QUAD_MEM], v_u, 3, self.quad.gains.ramp_time)
            new_command(u[ROVER_MEM], v_v, 2, self.diff.gains.ramp_time)
        else:
            cmd = u[:5].tolist()  # the held command as Python floats
            c = self._d.ctrl
            a = self._act
            c[a[0]], c[a[1]], c[a[2]], c[a[3]], c[a[4]] = cmd
            speed = math.hypot(cmd[3], cmd[4])
            heading_err = _wrap(math.atan2(cmd[4], cmd[3]) - self.rover_yaw())
            c[a[5]] = max(-6.0, min(6.0, 4.0 * heading_err)) if speed > 0.05 else 0.0

    def _onboard(self) -> None:
        d = self._d
        u = d.userdata
        rot = d.xmat[self._uav_body].reshape(3, 3)
        dof = self._uav_dof
        self.quad.thrusts(
            u[QUAD_MEM], d.qvel[dof : dof + 3], rot, d.qvel[dof + 3 : dof + 6], self._m.opt.timestep,
            self._thrusts,
        )  # fmt: skip
        d.ctrl[self._rotors] = self._thrusts
        mem, ramp = u[ROVER_MEM], self.diff.gains.ramp_time
        v_v = (ramped(mem, 0, 2, ramp), ramped(mem, 1, 2, ramp))
        mem[4] += self._m.opt.timestep
        d.ctrl[self._wheels] = self.diff.wheel_speeds(v_v, self.rover_yaw())

    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` physics steps; count the substeps with a vehicle–obstacle contact.

        Keeps dm_control's contract (``mj_step1`` has run for the current state): each substep is
        ``mj_step2`` then ``mj_step1``, so positions and contacts are current after every one.
        """
        m, d = self._m, self._d
        contacts = 0
        dynamic = self.fidelity == "dynamic"
        warned = self._warnings.tolist()  # MuJoCo's warning counts, only ever increasing
        for _ in range(nstep):
            if dynamic:
                self._onboard()
            mujoco.mj_step2(m, d)
            mujoco.mj_step1(m, d)
            if d.ncon and self._touches_obstacle():
                contacts += 1
        if self._warnings.tolist() != warned:
            self._report_warnings(warned)
        d.userdata[CONTACT_SUBSTEPS] = contacts

    def _report_warnings(self, before: list) -> None:
        """dm_control's verdict on the warnings MuJoCo raised since the counts were ``before``
        (``check_invalid_state``, whose context costs more than a substep when run every step):
        a ``PhysicsError``, or a logged warning inside ``suppress_physics_errors``."""
        with self.check_invalid_state():
            self._warnings_before[:] = before  # judged against the counts before the step


class ChainPhysics(LOSPhysics):
    """A relay chain's scene (spec §9): :class:`LOSPhysics` with ``K`` more quadrotors
    (:func:`mjlos.sim.mjcf.relay_prefix`), each following its own held velocity command with its
    own onboard controller (dynamic fidelity). The UAVs' rows are the relays then the scout
    (``uav/``), as :class:`~mjlos.core.chain.ChainController` takes them."""

    @classmethod
    def from_chain(cls, world: World, starts, fidelity: str = "kinematic") -> ChainPhysics:
        """The scene of ``world`` with relays at ``starts[:-1]`` (``starts (K + 1, 3)``: the
        scout's row, last, is the world's UAV start)."""
        return cls.from_xml_string(mjcf.to_xml(world, fidelity, np.asarray(starts)[:-1]))

    def _reload_from_data(self, data) -> None:
        super()._reload_from_data(data)
        m = self._m
        k = (m.nuserdata - mjcf.USERDATA) // mjcf.RELAY_USERDATA
        names = [mjcf.relay_prefix(i) for i in range(k)]
        self.relays = k
        self._relay_sites = _ids(m, _SITE, [p + "center" for p in names])
        base = [mjcf.USERDATA + mjcf.RELAY_USERDATA * i for i in range(k)]
        self._relay_cmd = [slice(b, b + 3) for b in base]
        self._relay_mem = [slice(b + 3, b + 3 + QUAD_MEMORY) for b in base]
        if self.fidelity == "dynamic":
            self._relay_quads = [QuadrotorOnboard.from_model(m, self.quad_gains, p) for p in names]
            self._relay_rotors = [_ids(m, _OBJ.mjOBJ_ACTUATOR, [f"{p}thrust_{j}" for j in (1, 2, 3, 4)])
                                  for p in names]  # fmt: skip
            self._relay_bodies = _ids(m, _OBJ.mjOBJ_BODY, [p + "base" for p in names])
            self._relay_dofs = [
                int(m.jnt_dofadr[_ids(m, _OBJ.mjOBJ_JOINT, (p + "free",))[0]]) for p in names
            ]
        else:
            self._relay_act = [_ids(m, _OBJ.mjOBJ_ACTUATOR, [p + a for a in ("vx", "vy", "vz")])
                               for p in names]  # fmt: skip

    def uav_positions(self) -> np.ndarray:
        """``(K + 1, 3)``: the relays' centres, then the scout's."""
        x = self._d.site_xpos
        return np.vstack([x[self._relay_sites], x[self._uav_site][None]])

    def uav_velocities(self) -> np.ndarray:
        return np.vstack(
            [*(self._site_velocity(s) for s in self._relay_sites), self.uav_velocity()]
        )

    def set_commands(self, v_u, v_v) -> None:
        """Hold ``v_u (K + 1, 3)`` (relays, then the scout) and the rover's ``v_v``."""
        v_u = np.asarray(v_u, dtype=float)
        self.set_command(v_u[-1], v_v)
        u = self._d.userdata
        for i in range(self.relays):
            u[self._relay_cmd[i]] = v_u[i]
            if self.fidelity == "dynamic":
                new_command(u[self._relay_mem[i]], v_u[i], 3, self._relay_quads[i].gains.ramp_time)
            else:
                self._d.ctrl[self._relay_act[i]] = v_u[i]

    def _onboard(self) -> None:
        super()._onboard()
        d = self._d
        u = d.userdata
        for i in range(self.relays):
            rot = d.xmat[self._relay_bodies[i]].reshape(3, 3)
            dof = self._relay_dofs[i]
            self._relay_quads[i].thrusts(
                u[self._relay_mem[i]], d.qvel[dof : dof + 3], rot, d.qvel[dof + 3 : dof + 6],
                self._m.opt.timestep, self._thrusts,
            )  # fmt: skip
            d.ctrl[self._relay_rotors[i]] = self._thrusts

    def draw_task(self, scene: mujoco.MjvScene, height_px: int = 240) -> None:
        """Every link in its ray verdict's colour and a marker on each vehicle."""
        uavs = self.uav_positions()
        nodes = np.vstack([self.rover_position(), uavs])
        overlay.draw_links(scene, nodes, self.link_rays(), TASK_LINE_PX, height_px)
        self._draw_markers(scene, list(uavs), height_px)

    def link_rays(self) -> np.ndarray:
        """``(K + 1,) bool``: each link of the chain clear by ``mj_ray`` (link 0 the rover's)."""
        nodes = [self.rover_position(), *self.uav_positions()]
        return np.array([self.ray_clear(nodes[j + 1], nodes[j]) for j in range(len(nodes) - 1)])
