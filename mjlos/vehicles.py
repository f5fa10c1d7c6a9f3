"""Onboard controllers of the dynamic vehicles, pure numpy (the MuJoCo edge feeds them state).

- :class:`QuadrotorOnboard`: velocity command → desired acceleration → thrust vector and
  attitude (geometric SO(3) tracking, Lee, Leok & McClamroch 2010) → four rotor thrusts.
- :class:`DiffDriveOnboard`: planar velocity command of a reference point ahead of the axle →
  (v, ω) by feedback linearisation → wheel speeds.
"""

from __future__ import annotations

from dataclasses import dataclass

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

    def thrusts(
        self, v_cmd: np.ndarray, vel: np.ndarray, rot: np.ndarray, omega: np.ndarray
    ) -> np.ndarray:
        """Rotor thrusts (4,) N from the commanded and measured world velocity (3,), the body
        rotation matrix (3, 3) and the body angular velocity (3,)."""
        p = self.params
        acc = p.k_vel * (np.asarray(v_cmd) - vel)
        h = float(np.hypot(acc[0], acc[1]))
        if h > p.acc_max:
            acc[:2] *= p.acc_max / h
        force = p.mass * (acc + [0.0, 0.0, GRAVITY])
        force[2] = max(force[2], 0.2 * p.mass * GRAVITY)
        fh = float(np.hypot(force[0], force[1]))
        lim = force[2] * np.tan(p.tilt_max)
        if fh > lim:
            force[:2] *= lim / fh
        b3 = force / np.linalg.norm(force)
        b2 = np.cross(b3, [1.0, 0.0, 0.0])
        b2 /= np.linalg.norm(b2)
        r_d = np.column_stack([np.cross(b2, b3), b2, b3])
        thrust = float(force @ rot[:, 2])
        e = 0.5 * (r_d.T @ rot - rot.T @ r_d)
        e_r = np.array([e[2, 1], e[0, 2], e[1, 0]])
        torque = -self._k_r * e_r - self._k_w * omega + np.cross(omega, self._j * omega)
        f = self._mix_inv @ np.array([thrust, *torque])
        return np.clip(f, 0.0, p.thrust_max)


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
