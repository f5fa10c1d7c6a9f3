"""``mjlos vehicles``: how the simulated vehicles follow velocity commands, both fidelities.

The quadrotor: hover drift over 3 s, then a 2 m/s step along x (10–90 % rise time, overshoot,
final error, largest tilt), and a ramp: from rest to 2.5 m/s at 4 m/s², then a 90° turn at the
same rate, the tracking error at the end of every 0.1 s period. The dynamic quadrotor is shown
with today's cascade and with the pre-issue-15 P loop (``legacy``). The rover: its mean velocity
at a constant command (straight ahead, 100° to its heading), a 1.5 m/s step and a 2 m/s ramp
with a turn at 2 m/s². (``mjlos.sim.responses`` measures them.)
"""

from __future__ import annotations

import argparse
import json

from mjlos.sim.mjcf import FIDELITIES
from mjlos.sim.responses import measure_all


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="mjlos vehicles", description=__doc__)
    p.add_argument("--json", action="store_true")
    return p.parse_args(argv)


def _quad_line(label: str, q: dict) -> str:
    s, r = q["step"], q["ramp"]
    return (
        f"{label:<26} step: hover drift {100 * s['hover_drift_m']:.2f} cm, rise {s['rise_time_s']:.2f} s, "
        f"overshoot {s['overshoot_pct']:.1f} %, final error {s['final_error_m_s']:.3f} m/s, max tilt "
        f"{s['max_tilt_rad']:.2f} rad | ramp 4 m/s² + 90° turn: error {r['changing_median_m_s']:.3f} "
        f"median, {r['changing_max_m_s']:.3f} max, {r['final_m_s']:.3f} at the end [m/s]"
    )


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    res = measure_all()
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    for f in FIDELITIES:
        r = res[f]
        print(_quad_line(f"{f} quadrotor", r["quadrotor"]))
        if "quadrotor_legacy" in r:
            print(_quad_line(f"{f} quadrotor (legacy P)", r["quadrotor_legacy"]))
        rv = r["rover"]
        turns = ", ".join(
            f"{k} {100 * rv[k]['relative_error']:.1f} % off" for k in ("straight", "turn_100deg")
        )
        print(
            f"{f + ' rover':<26} constant command: {turns} | step 1.5 m/s: rise "
            f"{rv['step']['rise_time_s']:.2f} s, overshoot {rv['step']['overshoot_pct']:.1f} % | ramp 2 m/s² "
            f"+ 90° turn: error {rv['ramp']['changing_median_m_s']:.3f} median, "
            f"{rv['ramp']['changing_max_m_s']:.3f} max, {rv['ramp']['final_m_s']:.3f} at the end [m/s]"
        )
    return 0
