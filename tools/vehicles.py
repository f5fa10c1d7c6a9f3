"""``mjlos vehicles``: how the simulated vehicles follow velocity commands, both fidelities.

The quadrotor: hover drift over 3 s, then a 2 m/s step along x (10–90 % rise time, overshoot,
final error, largest tilt). The rover: the mean velocity over the last second of 4 s at a
constant planar command, straight ahead and at 100° to its heading.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from mjlos.mjcf import FIDELITIES
from mjlos.sim import LOSPhysics
from mjlos.world import WorldConfig, sample_world


def _physics(fidelity: str) -> tuple[LOSPhysics, int]:
    ph = LOSPhysics.from_world(sample_world(WorldConfig(n_obstacles=0), 0), fidelity)
    ph.reset_to_start()
    return ph, round(0.1 / ph.model.opt.timestep)


def quadrotor_response(fidelity: str = "dynamic", step: float = 2.0) -> dict:
    """Hover 3 s, then command ``step`` m/s along x for 4 s; sampled at every physics step."""
    ph, n = _physics(fidelity)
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
    dt = ph.model.opt.timestep
    rise = float((np.argmax(vx >= 0.9 * step) - np.argmax(vx >= 0.1 * step)) * dt)
    return {
        "hover_drift_m": drift,
        "rise_time_s": rise,
        "overshoot_pct": float(100.0 * max(vx.max() - step, 0.0) / step),
        "final_error_m_s": float(abs(vx[-1] - step)),
        "max_tilt_rad": float(tilt),
        "altitude_change_m": float(ph.uav_position()[2] - p0[2]),
    }


def rover_tracking(fidelity: str = "dynamic") -> dict:
    """Mean velocity over the last of 4 s at two constant commands, and its error."""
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
    return out


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="mjlos vehicles", description=__doc__)
    p.add_argument("--json", action="store_true")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    res = {f: {"quadrotor": quadrotor_response(f), "rover": rover_tracking(f)} for f in FIDELITIES}
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    for f, r in res.items():
        q = r["quadrotor"]
        print(
            f"{f:<9} quadrotor: hover drift {100 * q['hover_drift_m']:.2f} cm; 2 m/s step: rise (10-90 %) "
            f"{q['rise_time_s']:.3f} s, overshoot {q['overshoot_pct']:.1f} %, final error "
            f"{q['final_error_m_s']:.3f} m/s, max tilt {q['max_tilt_rad']:.3f} rad"
        )
        for label, t in r["rover"].items():
            print(
                f"{f:<9} rover {label:<11}: command {np.round(t['command_m_s'], 2).tolist()} m/s -> "
                f"{np.round(t['mean_velocity_m_s'], 3).tolist()} m/s ({100 * t['relative_error']:.1f} % off)"
            )
    return 0
