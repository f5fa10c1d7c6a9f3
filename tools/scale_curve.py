"""The cost-versus-N curve of docs/scale.md, with the default controller (every cylinder).

``python tools/scale_curve.py [OUT.json]`` prints (and writes) one row per world size of
:data:`mjlos.experiments.scale.SIZES` up to 2 880 cylinders: ``sample_world``'s time (fastest of
two) and ``Controller.step``'s median on the proposed controller's own 300-step rollout (best
of two rounds). It uses only what every mjlos since the layers-as-folders layout has, so the
same file measures an older checkout installed in its own environment (the "before" curve).
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from mjlos.core.controller import Controller
from mjlos.core.world import WorldConfig, sample_world
from mjlos.experiments.episode import rollout

SIZES = ((45, 100.0), (180, 200.0), (720, 400.0), (2880, 800.0))  # the dense density


def _sample_s(cfg: WorldConfig) -> float:
    t0 = time.perf_counter()
    sample_world(cfg, 0)
    return time.perf_counter() - t0


def _step_us(ctl: Controller, x_u: np.ndarray, x_v: np.ndarray) -> float:
    ctl.reset()
    ctl.step(x_u[0], x_v[0])  # the route is planned here: not a step's cost
    t = []
    for a, b in zip(x_u[1:], x_v[1:]):
        t0 = time.perf_counter_ns()
        ctl.step(a, b)
        t.append(time.perf_counter_ns() - t0)
    return float(np.median(t)) * 1e-3


def curve() -> list[dict]:
    rows = []
    for n, side in SIZES:
        cfg = WorldConfig(n_obstacles=n, field_size=side, goal_v=(side, side))
        sample_world(cfg, 1)  # compiled or loaded from the cache
        world = sample_world(cfg, 0)
        tr = rollout(world, max_steps=300)
        ctl = Controller.from_world(world)
        rows.append({"n": n, "side_m": side,
                     "sample_ms": min(_sample_s(cfg) for _ in range(2)) * 1e3,
                     "step_us": min(_step_us(ctl, tr.x_u, tr.x_v) for _ in range(2))})  # fmt: skip
        print(json.dumps(rows[-1]), flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    rows = curve()
    if argv:
        with open(argv[0], "w", encoding="utf-8") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
