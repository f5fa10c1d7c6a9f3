"""The dm_control task's step against its C-level floor, for one checkout or several side by side.

``python tools/task_time.py [ROOT ...] [--rounds 3]`` runs
:func:`mjlos.experiments.scale.task_floor`'s measurement (dense seed 0, the kinematic task driven
by the proposed controller; the floor: the same controller calls on the recorded states, each
followed by the task's substeps of ``mj_step`` and one ``mj_ray`` on a bare ``MjData``) with mjlos
imported from each checkout ``ROOT`` (default: this one), in a fresh process per round, the
checkouts alternating (``--interleave``: the floor timed after each task step instead, with a
second controller). The measuring code is this file's, so that older checkouts are timed the
same way. It prints each checkout's median over the rounds of the task step, the floor and their
ratio (thread CPU time, µs), and the rounds' ratios.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

_CHILD = """
import json, sys, time
sys.path.insert(0, {root!r})
import mjlos
mjlos.__path__.append({root!r})  # mjlos.tasks from the checkout's tasks/, as installed
import mujoco
import numpy as np
import mjlos.tasks
from mjlos.core.config import ControllerConfig
from mjlos.core.controller import Controller
from mjlos.core.world import sample_world
from mjlos.sim.mjcf import OBSTACLE_GROUP
assert mjlos.tasks.__file__.startswith({root!r}), mjlos.tasks.__file__
clock = time.thread_time_ns
world = sample_world("dense", 0)
cfg = ControllerConfig()
env = mjlos.tasks.make_environment(world, "kinematic", cfg, max_steps=400)
ctl = Controller.from_world(world, cfg)
model = env.physics.model.ptr
data = mujoco.MjData(model)
substeps = round(env.control_timestep() / model.opt.timestep)
groups = np.zeros(6, dtype=np.uint8)
groups[OBSTACLE_GROUP] = 1
hit = np.zeros(1, dtype=np.int32)
ctl2 = Controller.from_world(world, cfg)  # the floor's calls, when interleaved


def floor(x_u, x_v, c):
    t0 = clock()
    c.step(x_u, x_v)
    for _ in range(substeps):
        mujoco.mj_step(model, data)
    mujoco.mj_ray(model, data, x_u, x_v - x_u, groups, 1, -1, hit)
    return clock() - t0


best = {{"task_us": np.inf, "floor_us": np.inf}}
for _ in range({repeat}):
    ts, states, t_task, t_floor = env.reset(), [], [], []
    ctl.reset()
    ctl2.reset()
    while not ts.last():
        o = ts.observation
        t0 = clock()
        out = ctl.step(o["uav_position"], o["rover_position"])
        ts = env.step(np.concatenate([out.v_u, out.v_v[:2]]))
        t_task.append(clock() - t0)
        states.append((o["uav_position"], o["rover_position"]))
        if {interleave}:
            t_floor.append(floor(*states[-1], ctl2))
    if not {interleave}:
        ctl.reset()
        t_floor = [floor(x_u, x_v, ctl) for x_u, x_v in states]
    best["task_us"] = min(best["task_us"], float(np.median(t_task)) * 1e-3)
    best["floor_us"] = min(best["floor_us"], float(np.median(t_floor)) * 1e-3)
best["ratio"] = best["task_us"] / best["floor_us"]
print(json.dumps(best))
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("roots", nargs="*", default=[str(Path(__file__).resolve().parents[1])])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=3, help="episodes per process, best kept")
    ap.add_argument("--interleave", action="store_true",
                    help="time the floor after each task step (a second controller makes its "
                    "calls), not episode by episode as mjlos bench --scale does")  # fmt: skip
    a = ap.parse_args(argv)
    roots = [str(Path(r).resolve()) for r in a.roots]
    rows = {r: [] for r in roots}
    for _ in range(a.rounds):
        for r in roots:
            code = _CHILD.format(root=r, repeat=a.repeat, interleave=a.interleave)
            res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
            if res.returncode:
                sys.exit(f"{r}: {res.stderr.strip().splitlines()[-1]}")
            rows[r].append(json.loads(res.stdout.strip().splitlines()[-1]))
    for r in roots:
        med = {k: statistics.median(x[k] for x in rows[r]) for k in rows[r][0]}
        ratios = " ".join(f"{x['ratio']:.2f}" for x in rows[r])
        print(f"{r}: task {med['task_us']:.1f} µs, floor {med['floor_us']:.1f} µs, "
              f"ratio {med['ratio']:.2f} (rounds: {ratios})")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
