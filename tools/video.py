"""``mjlos video RUN_DIR --out FILE.mp4``: a finished run rendered offscreen to H.264 mp4.

Each frame poses the MuJoCo model from the recorded ``qpos`` (attitudes exact; runs without it are
posed from the positions) and draws the LOS segment (green clear, red blocked), both trails and
a line of text (t, Φ̄, LOS state). Headless with MUJOCO_GL=egl (the default).
"""

from __future__ import annotations

import argparse
import time

from mjlos.experiments.runfolder import load_run, run_files
from mjlos.io import check_output
from mjlos.tools.common import ascii_int
from mjlos.viz.video import CAMERAS, VideoConfig, frame_at, frame_steps, render_run, write_png


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """The options, checked (``config``, a :class:`VideoConfig`, added)."""
    d = VideoConfig()
    p = argparse.ArgumentParser(
        prog="mjlos video",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run directory written by mjlos run")
    p.add_argument("--out", required=True, help="the .mp4 file to write (.png with --frame)")
    p.add_argument("--camera", choices=CAMERAS, default=d.camera, help=f"(default {d.camera})")
    p.add_argument("--width", type=ascii_int, default=d.width, help=f"pixels (default {d.width})")
    p.add_argument(
        "--height", type=ascii_int, default=d.height, help=f"pixels (default {d.height})"
    )
    p.add_argument(
        "--fps", type=ascii_int, default=d.fps, help=f"frames per second (default {d.fps})"
    )
    p.add_argument(
        "--stride",
        type=ascii_int,
        default=d.stride,
        help="control steps per frame (default 1); the cost follows the frames: 2 halves it",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--shadows",
        action="store_true",
        help="2.6x slower a frame on Mesa's CPU renderer: 108 vs 42 ms at 640x480",
    )
    g.add_argument("--no-shadows", action="store_true", help="(the default)")
    p.add_argument("--no-overlay", action="store_true", help="no text line")
    p.add_argument("--no-trails", action="store_true")
    p.add_argument("--no-legend", action="store_true", help="no rings round the vehicles, no key")
    p.add_argument(
        "--frame", type=ascii_int, help="write this one step as a PNG instead (-1: the last)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    suffix = ".mp4" if args.frame is None else ".png"  # --frame: one step as a picture
    check_output(args.out, "--out", suffix, protected=run_files(args.run_dir, "RUN_DIR"))
    args.config = VideoConfig(
        camera=args.camera,
        width=args.width,
        height=args.height,
        fps=args.fps,
        stride=args.stride,
        shadows=args.shadows,
        overlay=not args.no_overlay,
        trails=not args.no_trails,
        legend=not args.no_legend,
    )
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    cfg = args.config
    run = load_run(args.run_dir)
    if args.frame is not None:
        write_png(args.out, frame_at(run, args.frame, cfg))
        print(
            f"wrote {args.out}: step {args.frame} of {run.path}, {cfg.width}x{cfg.height} ({cfg.camera})"
        )
        return 0
    t0 = time.perf_counter()
    out = render_run(run, args.out, cfg, progress=not args.quiet)
    n = len(frame_steps(len(run.arrays["t"]), cfg.stride))
    dt = time.perf_counter() - t0
    print(
        f"wrote {out}: {n} frames {cfg.width}x{cfg.height} at {cfg.fps} fps ({cfg.camera}), "
        f"rendered in {dt:.1f} s ({n / dt:.1f} frames/s)"
    )
    return 0
