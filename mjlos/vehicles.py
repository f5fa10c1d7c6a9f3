"""Onboard controllers of the dynamic vehicles, pure numpy (the MuJoCo edge feeds them state).

- :class:`QuadrotorOnboard`: velocity command → desired acceleration → thrust vector and
  attitude (geometric SO(3) tracking, Lee, Leok & McClamroch 2010) → four rotor thrusts.
- :class:`DiffDriveOnboard`: planar velocity command of a reference point ahead of the axle →
  (v, ω) by feedback linearisation → wheel speeds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

__all__ = ["DiffDriveOnboard", "QuadrotorOnboard", "QuadrotorParams", "RoverParams"]

GRAVITY = 9.81


@dataclass(frozen=True)
class QuadrotorParams:
    """Airframe of ``assets/uav_dynamic.xml`` and the onboard gains."""

    mass: float = 1.5  # kg
    inertia: tuple[float, float, float] = (0.0347, 0.0347, 0.0577)  # kg m²
    arm: float = 0.16  # rotor x/y offset [m] (X configuration)
    yaw_coeff: float = 0.016  # rotor drag torque per newton of thrust [m]
    thrust_max: float = 8.0  # per rotor [N]
    k_vel: float = 4.0  # velocity loop gain [1/s]
    acc_max: float = 6.0  # horizontal acceleration limit [m/s²]
    tilt_max: float = 0.6  # rad
    att_wn: float = 14.0  # attitude loop natural frequency [rad/s]
    att_zeta: float = 0.9


class QuadrotorOnboard:
    """Cascaded velocity → attitude → rotor-thrust controller, yaw held at 0."""

    def __init__(self, params: QuadrotorParams | None = None):
        p = self.params = params or QuadrotorParams()
        j = np.array(p.inertia)
        self._j = j
        self._k_r = j * p.att_wn**2
        self._k_w = j * 2.0 * p.att_zeta * p.att_wn
        a, c = p.arm, p.yaw_coeff
        # rows: collective thrust, roll, pitch, yaw torque; columns: rotors 1..4 of the asset
        xy = np.array([[a, a], [-a, a], [-a, -a], [a, -a]])
        yaw = np.array([-c, c, -c, c])
        self._mix_inv = np.linalg.inv(np.vstack([np.ones(4), xy[:, 1], -xy[:, 0], yaw]))
        self._gains = np.array(
            [
                p.mass,
                p.k_vel,
                p.acc_max,
                np.tan(p.tilt_max),
                p.thrust_max,
                *self._k_r,
                *self._k_w,
                *j,
            ]
        )

    def thrusts(
        self, v_cmd: np.ndarray, vel: np.ndarray, rot: np.ndarray, omega: np.ndarray
    ) -> np.ndarray:
        """Rotor thrusts (4,) N from the commanded and measured world velocity (3,), the body
        rotation matrix (3, 3) and the body angular velocity (3,)."""
        out = np.empty(4)
        _quad_thrusts(
            self._gains, self._mix_inv, np.asarray(v_cmd, float), np.asarray(vel, float),
            np.ascontiguousarray(rot, float), np.asarray(omega, float), out,
        )  # fmt: skip
        return out


@numba.njit(cache=True)
def _quad_thrusts(g, mix_inv, v_cmd, vel, rot, omega, out):
    """The cascade of :class:`QuadrotorOnboard`, compiled (it runs at every physics substep).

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
    b3 = np.array([fx / fn, fy / fn, fz / fn])
    b2 = np.array([0.0, b3[2], -b3[1]])  # b3 × x̂
    b2 /= math.sqrt(b2[1] * b2[1] + b2[2] * b2[2])
    b1 = np.array(
        [
            b2[1] * b3[2] - b2[2] * b3[1],
            b2[2] * b3[0] - b2[0] * b3[2],
            b2[0] * b3[1] - b2[1] * b3[0],
        ]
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
class RoverParams:
    """Geometry of ``assets/rover_dynamic.xml`` and the steering limits."""

    wheel_radius: float = 0.1  # m
    track: float = 0.4  # wheel separation [m]
    lookahead: float = 0.15  # steered point ahead of the chassis centre [m]
    omega_max: float = 6.0  # rad/s
    speed_max: float = 6.0  # m/s


class DiffDriveOnboard:
    """Feedback linearisation of the point P = centre + ℓ (cos ψ, sin ψ):
    ``v = cos ψ ẋ_P + sin ψ ẏ_P``, ``ω = (−sin ψ ẋ_P + cos ψ ẏ_P)/ℓ``; P then moves as commanded
    and the centre follows it, ℓ behind."""

    def __init__(self, params: RoverParams | None = None):
        self.params = params or RoverParams()

    def wheel_speeds(self, v_cmd: np.ndarray, yaw: float) -> np.ndarray:
        """Left and right wheel angular velocities (2,) rad/s for a planar command (≥ 2,) m/s."""
        p = self.params
        c, s = np.cos(yaw), np.sin(yaw)
        v = float(np.clip(c * v_cmd[0] + s * v_cmd[1], -p.speed_max, p.speed_max))
        w = float(np.clip((-s * v_cmd[0] + c * v_cmd[1]) / p.lookahead, -p.omega_max, p.omega_max))
        half = 0.5 * p.track
        return np.array([v - w * half, v + w * half]) / p.wheel_radius
