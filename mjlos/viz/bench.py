"""What the viz edges cost on this machine: ``python -m mjlos.viz.bench`` (prints a table).

- video: frames per second of :func:`mjlos.viz.video.render_run` (pose, scene geoms, render,
  H.264 encode) at 640×480 and 1280×720, with and without shadows;
- ``mjlos run --save``: the episode and its run directory, without and with the recording
  written after it (the ratio of wall times; the issue's target is 1.3× for the kinematic
  fidelity);
- live logging: a MuJoCo episode loop (controller + physics + ray) with a :class:`RunLogger`
  streaming every step, against the same loop without it;
- replay: a 600-step run directory into an .rrd (load, pose, send, write), with and without qpos.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from mjlos.viz import demo

__all__ = ["bench_replay", "bench_rerun_overhead", "bench_run_save", "bench_video", "main"]


def bench_video(
    run_dir: Path, sizes=((640, 480), (1280, 720)), frames: int = 40, camera: str = "follow"
) -> list[dict]:
    """Frames per second rendering ``frames`` frames of ``run_dir`` to mp4, per size and shadows."""
    from mjlos.experiments.runfolder import load_run
    from mjlos.viz.video import VideoConfig, frame_steps, render_run

    run = load_run(run_dir)
    stride = max(1, len(run.arrays["t"]) // frames)
    n = len(frame_steps(len(run.arrays["t"]), stride))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for w, h in sizes:
            for shadows in (True, False):
                cfg = VideoConfig(camera=camera, width=w, height=h, stride=stride, shadows=shadows)
                t0 = time.perf_counter()
                render_run(run, Path(tmp) / "b.mp4", cfg)
                dt = time.perf_counter() - t0
                rows.append({"size": f"{w}x{h}", "shadows": shadows, "frames": n, "fps": n / dt})
    return rows


def _episode(world, steps: int, logger=None, fidelity: str = "kinematic") -> float:
    """Wall time of an episode through the one loop on the bare physics (``steps`` control
    steps), optionally logging every step to ``logger``."""
    from mjlos.core.controller import Controller
    from mjlos.experiments.episode import run_episode
    from mjlos.sim.physics import LOSPhysics
    from mjlos.tasks.plants import PhysicsPlant

    plant = PhysicsPlant(LOSPhysics.from_world(world, fidelity), 0.1)
    ctl = Controller.from_world(world)
    ctl.step(world.start_u, world.start_v)  # compile (numba) outside the timing

    t0 = time.perf_counter()
    log = logger.on_step(0.1) if logger is not None else None
    run_episode(ctl, plant, world.goal_u, world.goal_v, steps, None, log)
    if logger is not None:
        logger.flush()
    return time.perf_counter() - t0


def bench_rerun_overhead(
    world, steps: int = 462, repeats: int = 3, fidelity: str = "kinematic"
) -> dict:
    """Best-of-``repeats`` loop time without and with Rerun logging to a file (batched and per step)."""
    import rerun as rr

    from mjlos.viz.rerun_log import RunLogger

    out = {"steps": steps, "fidelity": fidelity}
    out["bare_s"] = min(_episode(world, steps, fidelity=fidelity) for _ in range(repeats))
    with tempfile.TemporaryDirectory() as tmp:
        for name, every in (("logged_s", 50), ("logged_every_step_s", 1)):
            best = np.inf
            for i in range(repeats):
                rec = rr.RecordingStream("mjlos_bench", recording_id=f"{name}{i}")
                rec.save(Path(tmp) / f"{name}{i}.rrd")
                logger = RunLogger(rec, flush_every=every)
                t0 = time.perf_counter()
                logger.log_world(world)
                _episode(world, steps, logger, fidelity)
                rec.flush()
                best = min(best, time.perf_counter() - t0)
                rec.disconnect()
            out[name] = best
    out["ratio"] = out["logged_s"] / out["bare_s"]
    out["overhead_us_per_step"] = 1e6 * (out["logged_s"] - out["bare_s"]) / (steps + 1)
    out["ratio_every_step"] = out["logged_every_step_s"] / out["bare_s"]
    return out


def bench_run_save(world, fidelity: str = "kinematic", repeats: int = 3) -> dict:
    """What ``mjlos run --save`` adds to a run: best-of-``repeats`` wall time of the episode
    and its run directory (``run`` + ``save``, what ``mjlos run`` does), without and with the
    recording written after it (load, pose, send, write)."""
    import rerun as rr

    from mjlos.experiments.runfolder import load_run
    from mjlos.experiments.study import RunOptions, run, save
    from mjlos.viz.rerun_log import blueprint, replay_run

    opts = RunOptions(fidelity=fidelity)
    run(world, RunOptions(fidelity=fidelity, max_steps=2))  # compile outside the timing
    out = {"fidelity": fidelity}
    best = {"run_s": np.inf, "run_save_s": np.inf}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):  # interleaved, so a shared machine's drift hits both alike
            for name, record in (("run_s", False), ("run_save_s", True)):
                t0 = time.perf_counter()
                ep = run(world, opts)
                folder = save(ep, Path(tmp) / f"{name}{i}")
                if record:
                    rec = rr.RecordingStream("mjlos_bench", recording_id=f"{name}{i}")
                    rec.save(Path(tmp) / f"{name}{i}.rrd", default_blueprint=blueprint(world))
                    replay_run(load_run(folder), rec)
                    rec.flush()
                    rec.disconnect()
                best[name] = min(best[name], time.perf_counter() - t0)
        out.update(best, steps=ep.metrics["steps"])
    out["ratio"] = out["run_save_s"] / out["run_s"]
    return out


def bench_replay(world, steps: int = 600, repeats: int = 3) -> dict:
    """Best-of-``repeats`` time to replay a ``steps``-step run directory into an .rrd."""
    import rerun as rr

    from mjlos.experiments.runfolder import load_run
    from mjlos.viz.rerun_log import blueprint, replay_run

    out = {"steps": steps}
    with tempfile.TemporaryDirectory() as tmp:
        plain = demo.write_run(Path(tmp) / "plain", world, demo.straight_run(world, steps))
        a, xml = demo.simulate(world, "kinematic", steps, goal_tol=None)
        posed = demo.write_run(Path(tmp) / "qpos", world, a, {"fidelity": "kinematic"}, xml)
        for name, run in (("no_qpos_s", plain), ("qpos_s", posed)):
            best = np.inf
            for i in range(repeats):
                t0 = time.perf_counter()  # what `mjlos replay RUN --save OUT.rrd` does
                rec = rr.RecordingStream("mjlos_bench", recording_id=f"{name}{i}")
                r = load_run(run)
                rec.save(Path(tmp) / f"{name}{i}.rrd", default_blueprint=blueprint(r.world))
                replay_run(r, rec)
                rec.flush()
                rec.disconnect()
                best = min(best, time.perf_counter() - t0)
            out[name] = best
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mjlos.viz.bench", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--frames", type=int, default=40, help="frames per video measurement")
    p.add_argument("--steps", type=int, default=462, help="episode steps for the Rerun overhead")
    args = p.parse_args(argv)
    from mjlos.core.world import sample_world

    world = sample_world("dense", 0)
    print("replay of a 600-step run into .rrd (load, pose, send, write; best of 3):")
    r = bench_replay(world)
    print(
        f"  positions only {r['no_qpos_s']:.3f} s   with qpos (MuJoCo posing) {r['qpos_s']:.3f} s"
    )
    for fidelity in ("kinematic", "dynamic"):
        r = bench_run_save(world, fidelity)
        print(f"mjlos run --save, {fidelity} ({r['steps']} steps, best of 3): run + run directory "
              f"{r['run_s']:.3f} s, with the recording {r['run_save_s']:.3f} s (×{r['ratio']:.2f})")  # fmt: skip
    for fidelity in ("kinematic", "dynamic"):
        print(
            f"live logging (--connect), {fidelity} MuJoCo loop of {args.steps} steps (best of 3):"
        )
        o = bench_rerun_overhead(world, args.steps, fidelity=fidelity)
        print(f"  bare {o['bare_s']:.3f} s   logged to .rrd {o['logged_s']:.3f} s (×{o['ratio']:.2f}, "
              f"+{o['overhead_us_per_step']:.0f} µs/step)   one send per step "
              f"{o['logged_every_step_s']:.3f} s (×{o['ratio_every_step']:.1f})")  # fmt: skip
    print("video (render_run: pose, geoms, render, H.264; follow camera):")
    with tempfile.TemporaryDirectory() as tmp:
        a, xml = demo.simulate(world, "kinematic", 200, goal_tol=None)
        run = demo.write_run(Path(tmp) / "v", world, a, {"fidelity": "kinematic"}, xml)
        for row in bench_video(run, frames=args.frames):
            shadows = "shadows" if row["shadows"] else "no shadows"
            print(
                f"  {row['size']:>9} {shadows:<10} {row['fps']:6.1f} frames/s ({row['frames']} frames)"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
