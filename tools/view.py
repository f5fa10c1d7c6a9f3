"""``mjlos view``: the dm_control viewer on a task, driven by the controller policy; or, with
``--web RUN``, a finished run (a run directory, or a ``.rrd`` recording) in Rerun's web viewer.

Opens a window (GLFW, so it needs a display); the viewer starts paused: press space to run,
``]``/``[`` to cycle the cameras (free, overview, uav_view, chase), backspace to restart, F1 for
help. The LOS segment is drawn between the vehicles, green while ``mj_ray`` finds it clear and
red while a cylinder blocks it. Without a display:
``xvfb-run -s "-screen 0 1280x720x24" mjlos view``.

``--web RUN`` serves the recording on local ports and prints the page to open (in any browser;
Ctrl-C stops it). ``--at STEP`` frames the 3D view on the link at that step (run directories);
``--screenshot OUT.png`` opens the page in headless Chromium instead (Debian's ``chromium`` and
the ``playwright`` package), pauses it at ``--at``, saves the picture and exits.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from mjlos.errors import InputError
from mjlos.experiments.methods import METHODS, make_policy, method_config
from mjlos.tools.common import ascii_int

DEFAULT_TASK = "recon_dense_kinematic"
XVFB_HINT = 'xvfb-run -s "-screen 0 1280x720x24" mjlos view'


def _use_glfw() -> None:
    """Select dm_control's GLFW backend (the viewer's only one) before dm_control is imported.

    ``import mjlos`` defaults MUJOCO_GL to egl, but dm_control reads it only on its own first
    import, which under ``mjlos view`` happens below, so overriding it here is enough.
    """
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise InputError(f"no display: DISPLAY is not set; without a screen run {XVFB_HINT}")
    render = sys.modules.get("dm_control._render")
    if render is not None and render.BACKEND != "glfw":
        raise InputError(
            f"dm_control was already imported with MUJOCO_GL={render.BACKEND}; the viewer needs "
            "glfw: run `mjlos view` in a fresh process"
        )
    os.environ["MUJOCO_GL"] = "glfw"
    # A headless backend imported earlier in a parent process (dm_control's EGL one sets it)
    # leaves PYOPENGL_PLATFORM=egl behind, and the viewer's GLFW window then gets no GL context.
    if os.environ.get("PYOPENGL_PLATFORM") in ("egl", "osmesa"):
        del os.environ["PYOPENGL_PLATFORM"]
    import glfw

    glfw.ERROR_REPORTING = "ignore"  # a failed init is reported below, in one line
    ok = glfw.init()
    glfw.ERROR_REPORTING = "warn"
    if not ok:
        display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        raise InputError(
            f"cannot open display {display!r} (DISPLAY); without a screen run {XVFB_HINT}"
        )


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="mjlos view", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--task", default=DEFAULT_TASK, help=f"task name (default {DEFAULT_TASK})")
    p.add_argument("--seed", type=ascii_int, default=0, help="world seed (default 0)")
    p.add_argument("--method", choices=tuple(METHODS), default="proposed")
    web = p.add_argument_group("the web viewer")
    web.add_argument("--web", metavar="RUN", help="a run directory or a .rrd file to serve")
    web.add_argument(
        "--at",
        type=ascii_int,
        metavar="STEP",
        help="frame (and with --screenshot pause at) this step",
    )
    web.add_argument("--port", type=ascii_int, help="the viewer page's port (default: a free one)")
    web.add_argument("--screenshot", metavar="OUT.png", help="save a picture of the page and exit")
    args = p.parse_args(argv)
    if args.web is None and (args.at is not None or args.port is not None or args.screenshot):
        raise InputError("--at, --port and --screenshot go with --web RUN")
    if args.port is not None and not 1024 <= args.port < 65536:
        raise InputError(f"--port: expected an integer in [1024, 65536), got {args.port}")
    if args.screenshot is not None:
        from mjlos.experiments.runfolder import run_files
        from mjlos.io import check_output

        web = Path(args.web)
        protected = {web: "the --web recording"} if web.suffix == ".rrd" else run_files(web, "RUN")
        check_output(args.screenshot, "--screenshot", ".png", protected)
    # the task name is checked by mjlos.tasks.load, after the GL backend is chosen
    from mjlos import checks

    args.seed = checks.task_seed(args.seed, "--seed")
    return args


def _web(args) -> int:
    import tempfile
    import time

    from mjlos.io import atomic_output
    from mjlos.viz.rerun_log import save_recording
    from mjlos.viz.web import WebViewer, screenshot

    src = Path(args.web)
    with tempfile.TemporaryDirectory() as tmp:
        if src.is_dir():
            rrd = save_recording(src, Path(tmp) / "run.rrd", focus_step=args.at)
        elif src.suffix == ".rrd" and src.is_file():
            rrd = src
        else:
            raise InputError(f"--web: expected a run directory or a .rrd file, got {args.web!r}")
        with WebViewer(rrd, web_port=args.port) as viewer:
            if args.screenshot:
                with atomic_output(args.screenshot, "--screenshot") as tmp:
                    screenshot(viewer.url, tmp, step=args.at)
                print(f"wrote {args.screenshot}")
                return 0
            print(f"serving {src} in Rerun's web viewer: open {viewer.url}   (Ctrl-C stops)")
            while True:
                time.sleep(1.0)


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    if args.web is not None:
        return _web(args)
    _use_glfw()
    from dm_control.viewer import application

    from mjlos.tasks import load
    from mjlos.tasks.plants import ControllerPolicy
    from mjlos.viz.video import draw_los

    cfg = method_config(args.method)
    env = load(args.task, seed=args.seed, config=cfg)
    policy = ControllerPolicy(make_policy(args.method, env.task.world))
    policy(env.reset())  # compile the kernel now (seconds on a cold numba cache), not in frame 1
    policy.reset()
    title = f"mjlos: {args.task} seed {args.seed} ({args.method})"
    app = application.Application(title=title, width=1280, height=720)
    physics = env.physics

    def draw_link(model, data, scene) -> None:  # the LOS segment, green clear / red blocked
        draw_los(scene, physics.uav_position(), physics.rover_position(), physics.los_ray(),
                 width_px=4.0, viewport_height=720, radius_m=0.15)  # fmt: skip

    # dm_control's Viewer draws a scene callback; its Application has no argument for one
    app._viewer._scene_callback = draw_link
    app.launch(env, policy)
    return 0
