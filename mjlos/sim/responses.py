"""How the simulated vehicles follow velocity commands: step and ramp responses (issue 15).

Each response runs one vehicle in an empty world, a command every control period Δt = 0.1 s,
and measures what a roboticist would: for a step, the 10–90 % rise time, the overshoot and
the final error; for a ramp (a command that changes by a bounded acceleration, as the
controller's shaped commands do) the tracking error ``‖v(t_{k+1}) − v_cmd(k)‖`` at the end of
each period. ``mjlos vehicles`` prints them for both fidelities, the pre-issue-15 quadrotor
cascade (:data:`mjlos.sim.vehicles.LEGACY_QUADROTOR`) beside today's.
"""

from __future__ import annotations

import math

import numpy as np

from mjlos.core.world import WorldConfig, sample_world
from mjlos.sim.mjcf import FIDELITIES
from mjlos.sim.physics import LOSPhysics
from mjlos.sim.vehicles import LEGACY_QUADROTOR, QuadrotorGains, RoverGains

__all__ = ["measure_all", "quadrotor_ramp", "quadrotor_step", "rover_ramp", "rover_step"]

CONTROL_DT = 0.1  # s, the control period of every response


def _physics(fidelity: str, gains: QuadrotorGains | None = None) -> tuple[LOSPhysics, int]:
    ph = LOSPhysics.from_world(sample_world(WorldConfig(n_obstacles=0), 0), fidelity)
    if gains is not None:
        ph.set_gains(gains, RoverGains())
    ph.reset_to_start()
    return ph, round(CONTROL_DT / ph.model.opt.timestep)


def _rise_overshoot(v: np.ndarray, target: float, dt: float) -> tuple[float, float]:
    rise = float((np.argmax(v >= 0.9 * target) - np.argmax(v >= 0.1 * target)) * dt)
    return rise, float(100.0 * max(v.max() - target, 0.0) / target)


def quadrotor_step(
    fidelity: str = "dynamic", step: float = 2.0, gains: QuadrotorGains | None = None
) -> dict:
    """Hover 3 s, then command ``step`` m/s along x for 4 s, sampled at every physics step:
    hover drift, rise time, overshoot, final error, largest tilt, altitude change."""
    ph, n = _physics(fidelity, gains)
    p0 = ph.uav_position()
    for _ in range(30):
        ph.set_command(np.zeros(3), np.zeros(2))
        ph.step(n)
    drift = float(np.linalg.norm(ph.uav_position() - p0))
    vx, tilt = [], 0.0
    for _ in range(40):
        ph.set_command(np.array([step, 0.0, 0.0]), np.zeros(2))
        for _ in range(n):
            ph.step(1)
            vx.append(ph.uav_velocity()[0])
            tilt = max(tilt, ph.uav_tilt())
    vx = np.array(vx)
    rise, over = _rise_overshoot(vx, step, ph.model.opt.timestep)
    return {
        "hover_drift_m": drift,
        "rise_time_s": rise,
        "overshoot_pct": over,
        "final_error_m_s": float(abs(vx[-1] - step)),
        "max_tilt_rad": float(tilt),
        "altitude_change_m": float(ph.uav_position()[2] - p0[2]),
    }


def ramp_commands(speed: float, accel: float, turn_deg: float, dims: int):
    """``(commands (K, dims), changing (K,))``: from rest along x to ``speed`` at ``accel`` per
    period, 2 s at that speed, a turn of ``turn_deg`` (the heading swinging so that the command
    changes by ``accel``), 2 s more; ``changing`` marks the periods of the ramp and the turn."""
    dv = accel * CONTROL_DT
    out = [np.array([min(speed, dv * k), 0.0]) for k in range(1, math.ceil(speed / dv) + 1)]
    changing = [True] * len(out) + [False] * 20
    out += [np.array([speed, 0.0])] * 20
    rate = dv / speed  # rad per period: the command turns by accel·Δt
    for k in range(1, math.ceil(math.radians(turn_deg) / rate) + 1):
        a = min(k * rate, math.radians(turn_deg))
        out.append(speed * np.array([math.cos(a), math.sin(a)]))
        changing.append(True)
    out += [out[-1]] * 20
    changing += [False] * 20
    cmds = np.array(out)
    cmds = np.hstack([cmds, np.zeros((len(cmds), dims - 2))]) if dims > 2 else cmds
    return cmds, np.array(changing)


def _errors(errs: list[float], changing: np.ndarray) -> dict:
    """The tracking errors while the command changes (median, largest) and at the end."""
    e = np.array(errs)
    return {"changing_median_m_s": float(np.median(e[changing])),
            "changing_max_m_s": float(e[changing].max()), "final_m_s": float(e[-1])}  # fmt: skip


def quadrotor_ramp(
    fidelity: str = "dynamic", speed: float = 2.5, accel: float = 4.0,
    gains: QuadrotorGains | None = None,
) -> dict:  # fmt: skip
    """The tracking error of :func:`ramp_commands` (a 90° turn) at the end of every period."""
    ph, n = _physics(fidelity, gains)
    cmds, changing = ramp_commands(speed, accel, 90.0, 3)
    errs = []
    for c in cmds:
        ph.set_command(c, np.zeros(2))
        ph.step(n)
        errs.append(float(np.linalg.norm(ph.uav_velocity() - c)))
    return _errors(errs, changing)


def rover_step(fidelity: str = "dynamic") -> dict:
    """The mean velocity over the last of 4 s at two constant commands, straight ahead and at
    100° to the heading, and its relative error; then a 1.5 m/s step along x sampled at every
    physics step: rise time and overshoot of the speed."""
    out = {}
    for label, cmd in (
        ("straight", np.array([1.06, 1.06])),
        ("turn_100deg", np.array([-0.5, 1.4])),
    ):
        ph, n = _physics(fidelity)
        xs = []
        for _ in range(40):
            ph.set_command(np.zeros(3), cmd)
            ph.step(n)
            xs.append(ph.rover_position()[:2])
        v = xs[-1] - xs[-11]  # m over the last second
        out[label] = {
            "command_m_s": cmd.tolist(),
            "mean_velocity_m_s": v.tolist(),
            "relative_error": float(np.linalg.norm(v - cmd) / np.linalg.norm(cmd)),
        }
    ph, n = _physics(fidelity)
    vx = []
    for _ in range(20):
        ph.set_command(np.zeros(3), np.array([1.5, 0.0]))
        for _ in range(n):
            ph.step(1)
            vx.append(ph.rover_velocity()[0])
    rise, over = _rise_overshoot(np.array(vx), 1.5, ph.model.opt.timestep)
    out["step"] = {"rise_time_s": rise, "overshoot_pct": over}
    return out


def rover_ramp(fidelity: str = "dynamic", speed: float = 2.0, accel: float = 2.0) -> dict:
    """The rover's tracking error of :func:`ramp_commands` (a 90° turn)."""
    ph, n = _physics(fidelity)
    cmds, changing = ramp_commands(speed, accel, 90.0, 2)
    errs = []
    for c in cmds:
        ph.set_command(np.zeros(3), c)
        ph.step(n)
        errs.append(float(np.linalg.norm(ph.rover_velocity()[:2] - c)))
    return _errors(errs, changing)


def measure_all() -> dict:
    """Every response above for both fidelities, ``{fidelity: {"quadrotor": {"step", "ramp"},
    "rover": {...}}}``, and at the dynamic fidelity the legacy quadrotor's too
    (``"quadrotor_legacy"``)."""
    res = {}
    for f in FIDELITIES:
        res[f] = {"quadrotor": {"step": quadrotor_step(f), "ramp": quadrotor_ramp(f)},
                  "rover": {**rover_step(f), "ramp": rover_ramp(f)}}  # fmt: skip
    res["dynamic"]["quadrotor_legacy"] = {
        "step": quadrotor_step("dynamic", gains=LEGACY_QUADROTOR),
        "ramp": quadrotor_ramp("dynamic", gains=LEGACY_QUADROTOR),
    }
    return res
