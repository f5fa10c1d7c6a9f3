"""Onboard controllers of the dynamic vehicles (the MuJoCo edge feeds them state).

- :class:`QuadrotorOnboard`: velocity command → desired acceleration → thrust vector and
  attitude (geometric SO(3) tracking, Lee, Leok & McClamroch 2010) → four rotor thrusts.
- :class:`DiffDriveOnboard`: planar velocity command of a reference point ahead of the axle →
  (v, ω) by feedback linearisation → wheel speeds.

The airframes (mass, inertia, rotor positions, drag torque, thrust range, wheel radius, track)
are read from the compiled MuJoCo model by :meth:`QuadrotorOnboard.from_model` and
:meth:`DiffDriveOnboard.from_model`; only the controllers' gains live here. Both controllers are
stateless: the command they follow is kept in ``mjData.userdata`` (:mod:`mjlos.sim`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from mjlos.jit import njit
from mjlos.mjcf import UAV_BODY

__all__ = ["DiffDriveOnboard", "QuadrotorGains", "QuadrotorOnboard", "RoverGains"]

GRAVITY = 9.81
UAV_ROTORS = tuple(f"uav/thrust_{k}" for k in (1, 2, 3, 4))  # actuator names, rotors 1..4
ROVER_WHEELS = ("rover/wheel_l", "rover/wheel_r")  # actuators (and the wheels' bodies, geoms)


def _id(model, kind, name: str) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise ValueError(f"model: no {kind.name[6:].lower()} named {name!r}")
    return i


@dataclass(frozen=True)
class QuadrotorGains:
    """Gains of the cascade (not properties of the airframe, which come from the model)."""

    k_vel: float = 4.0  # velocity loop gain [1/s]
    acc_max: float = 6.0  # horizontal acceleration limit [m/s²]
    tilt_max: float = 0.6  # rad
    att_wn: float = 14.0  # attitude loop natural frequency [rad/s]
    att_zeta: float = 0.9

    def command_limits(self) -> dict:
        """What a velocity-level controller must respect for this quadrotor to follow it
        (spec §7): commands that change at most 2/3 of its acceleration limit per second, and
        an approach to obstacles it can stop from at half that limit, answering a command
        ``1/k_vel`` seconds late (the velocity loop's time constant). ControllerConfig fields."""
        return {
            "accel_limit_u": 2.0 * self.acc_max / 3.0,
            "approach_accel_u": 0.5 * self.acc_max,
            "approach_delay_u": 1.0 / self.k_vel,
        }


class QuadrotorOnboard:
    """Cascaded velocity → attitude → rotor-thrust controller, yaw held at 0."""

    def __init__(
        self,
        mass: float,
        inertia: np.ndarray,
        rotor_xy: np.ndarray,
        yaw_coeff: np.ndarray,
        thrust_max: float,
        gains: QuadrotorGains | None = None,
    ):
        g = self.gains = gains or QuadrotorGains()
        j = np.asarray(inertia, dtype=float)
        self.mass = float(mass)
        self.thrust_max = float(thrust_max)
        # rows: collective thrust, roll, pitch, yaw torque; columns: the four rotors
        xy = np.asarray(rotor_xy, dtype=float)
        mix = np.vstack([np.ones(4), xy[:, 1], -xy[:, 0], np.asarray(yaw_coeff, dtype=float)])
        self._mix_inv = np.linalg.inv(mix)
        k_r = j * g.att_wn**2
        k_w = j * 2.0 * g.att_zeta * g.att_wn
        self._g = np.array(
            [self.mass, g.k_vel, g.acc_max, math.tan(g.tilt_max), self.thrust_max, *k_r, *k_w, *j]
        )

    @classmethod
    def from_model(cls, model, gains: QuadrotorGains | None = None) -> QuadrotorOnboard:
        """The airframe of the compiled model's ``uav/`` subtree: its mass and inertia, the rotor
        sites' positions, each thrust actuator's drag-torque gear and upper thrust limit."""
        body = _id(model, mujoco.mjtObj.mjOBJ_BODY, UAV_BODY)
        acts = [_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in UAV_ROTORS]
        sites = model.actuator_trnid[acts, 0]
        return cls(
            mass=float(model.body_subtreemass[body]),
            inertia=model.body_inertia[body].copy(),
            rotor_xy=model.site_pos[sites, :2].copy(),
            yaw_coeff=model.actuator_gear[acts, 5].copy(),
            thrust_max=float(model.actuator_ctrlrange[acts, 1].min()),
            gains=gains,
        )

    def thrusts(self, v_cmd, vel, rot, omega, out: np.ndarray | None = None) -> np.ndarray:
        """Rotor thrusts (4,) N from the commanded and measured world velocity (3,), the body
        rotation matrix (3, 3) and the body angular velocity (3,)."""
        out = np.empty(4) if out is None else out
        _quad_thrusts(self._g, self._mix_inv, v_cmd, vel, rot, omega, out)
        return out


@njit
def _quad_thrusts(g, mix_inv, v_cmd, vel, rot, omega, out) -> None:
    """The cascade of :class:`QuadrotorOnboard` (it runs at every physics substep).

    ``g = [mass, k_vel, acc_max, tan(tilt_max), thrust_max, K_R (3), K_ω (3), J (3)]``.
    Velocity error → acceleration (horizontal part capped) → thrust vector ``m(a + g ẑ)``
    (vertical part ≥ 0.2 m g, tilt capped) → desired attitude with yaw 0 → SO(3) attitude error
    ``e_R = ½ vee(R_dᵀR − RᵀR_d)`` → torque ``−K_R e_R − K_ω ω + ω × Jω`` → mixer, clipped.
    """
    mass, k_vel, acc_max, tan_tilt, f_max = g[0], g[1], g[2], g[3], g[4]
    ax = k_vel * (v_cmd[0] - vel[0])
    ay = k_vel * (v_cmd[1] - vel[1])
    az = k_vel * (v_cmd[2] - vel[2])
    h = math.hypot(ax, ay)
    if h > acc_max:
        ax *= acc_max / h
        ay *= acc_max / h
    fx, fy, fz = mass * ax, mass * ay, max(mass * (az + GRAVITY), 0.2 * mass * GRAVITY)
    fh = math.hypot(fx, fy)
    lim = fz * tan_tilt
    if fh > lim:
        fx *= lim / fh
        fy *= lim / fh
    fn = math.sqrt(fx * fx + fy * fy + fz * fz)
    b3 = (fx / fn, fy / fn, fz / fn)
    n2 = math.sqrt(b3[2] * b3[2] + b3[1] * b3[1])
    b2 = (0.0, b3[2] / n2, -b3[1] / n2)  # b3 × x̂, normalised
    b1 = (
        b2[1] * b3[2] - b2[2] * b3[1],
        b2[2] * b3[0] - b2[0] * b3[2],
        b2[0] * b3[1] - b2[1] * b3[0],
    )
    r_d = np.empty((3, 3))
    for i in range(3):
        r_d[i, 0], r_d[i, 1], r_d[i, 2] = b1[i], b2[i], b3[i]
    thrust = fx * rot[0, 2] + fy * rot[1, 2] + fz * rot[2, 2]
    e = np.zeros((3, 3))  # R_dᵀR − RᵀR_d
    for i in range(3):
        for k in range(3):
            acc = 0.0
            for m in range(3):
                acc += r_d[m, i] * rot[m, k] - rot[m, i] * r_d[m, k]
            e[i, k] = 0.5 * acc
    e_r = (e[2, 1], e[0, 2], e[1, 0])
    jw = (g[11] * omega[0], g[12] * omega[1], g[13] * omega[2])
    cross = (
        omega[1] * jw[2] - omega[2] * jw[1],
        omega[2] * jw[0] - omega[0] * jw[2],
        omega[0] * jw[1] - omega[1] * jw[0],
    )
    wrench = (
        thrust,
        -g[5] * e_r[0] - g[8] * omega[0] + cross[0],
        -g[6] * e_r[1] - g[9] * omega[1] + cross[1],
        -g[7] * e_r[2] - g[10] * omega[2] + cross[2],
    )
    for r in range(4):
        f = 0.0
        for c in range(4):
            f += mix_inv[r, c] * wrench[c]
        out[r] = min(max(f, 0.0), f_max)


@dataclass(frozen=True)
class RoverGains:
    """Steering of the differential-drive rover (its geometry comes from the model)."""

    lookahead: float = 0.15  # steered point ahead of the chassis centre [m]
    omega_max: float = 6.0  # rad/s
    speed_max: float = 6.0  # m/s


class DiffDriveOnboard:
    """Feedback linearisation of the point P = centre + ℓ (cos ψ, sin ψ):
    ``v = cos ψ ẋ_P + sin ψ ẏ_P``, ``ω = (−sin ψ ẋ_P + cos ψ ẏ_P)/ℓ``; P then moves as commanded
    and the centre follows it, ℓ behind."""

    def __init__(self, wheel_radius: float, track: float, gains: RoverGains | None = None):
        self.gains = gains or RoverGains()
        self.wheel_radius = float(wheel_radius)
        self.track = float(track)

    @classmethod
    def from_model(cls, model, gains: RoverGains | None = None) -> DiffDriveOnboard:
        """Wheel radius (the left wheel's contact sphere) and track (twice its lateral offset)."""
        geom = _id(model, mujoco.mjtObj.mjOBJ_GEOM, ROVER_WHEELS[0])
        body = _id(model, mujoco.mjtObj.mjOBJ_BODY, ROVER_WHEELS[0])
        return cls(
            float(model.geom_size[geom, 0]), 2.0 * abs(float(model.body_pos[body, 1])), gains
        )

    def wheel_speeds(self, v_cmd, yaw: float) -> np.ndarray:
        """Left and right wheel angular velocities (2,) rad/s for a planar command (≥ 2,) m/s."""
        g = self.gains
        c, s = math.cos(yaw), math.sin(yaw)
        v = min(max(c * v_cmd[0] + s * v_cmd[1], -g.speed_max), g.speed_max)
        w = min(max((-s * v_cmd[0] + c * v_cmd[1]) / g.lookahead, -g.omega_max), g.omega_max)
        half = 0.5 * self.track
        return np.array([v - w * half, v + w * half]) / self.wheel_radius
