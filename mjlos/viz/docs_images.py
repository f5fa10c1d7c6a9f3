"""The docs' pictures, made from real runs of the current controller.

``python -m mjlos.viz.docs_images docs/img`` runs the episodes below (MuJoCo, kinematic) and
writes:

- ``viz_topview.png``, ``viz_timeseries.png``, ``viz_eigen.png``: dense seed 0, the ``forward``
  mission;
- ``viz_topview_compare.png``: the same world with a 15 m lead, the straight-ahead spot of
  issue 8's starting point beside the viewpoint search;
- ``viz_frame_blocked.png``, ``viz_frame_clear.png``: the ``nlos_start`` scenario (dense seed
  0) at its first step, LOS blocked by the tower, and once it has been regained;
- ``viz_clutter.png``: a ``clutter`` world (seed 3), the rover's route round touching cylinders;
- ``viz_web.png``: Rerun's web viewer (``mjlos view --web``, headless Chromium) on the paper's
  Fig. 8 set-up with a sudden occluder (dense seed 0), at the moment the link is back;
  ``viz_frame_occluder.png``: the same moment in the follow camera. Skipped, with a line, where
  Chromium or playwright is missing.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import imageio.v2 as iio
import numpy as np

from mjlos.core.config import ControllerConfig
from mjlos.experiments.missions import MISSIONS
from mjlos.experiments.runfolder import load_run
from mjlos.experiments.scenarios import scenario
from mjlos.experiments.study import RunOptions, run, save
from mjlos.viz import figures
from mjlos.viz.video import VideoConfig, frame_at

# issue 8's starting point: the spot straight ahead, eq. 28's push, eq. 29's brake unbounded
BEFORE = dict(uav_goal="ahead", recovery_push=True, brake_timeout=1e9, pace_steps=0,
              leash_free=1e9, feedforward=False, route=False)  # fmt: skip


def _run_dir(tmp: Path, name: str, world, config: ControllerConfig, max_steps: int = 4000):
    ep = run(world, RunOptions(fidelity="kinematic", config=config, max_steps=max_steps))
    return load_run(save(ep, tmp / name)), ep.metrics


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0] if argv else "docs/img")
    out.mkdir(parents=True, exist_ok=True)
    forward, lead15 = MISSIONS["forward"], MISSIONS["lead15"]
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        world = forward.world("dense", 0)
        r, m = _run_dir(tmp, "forward", world, forward.config())
        title = f"dense seed 0, forward (10 m ahead at 20 m): LOS {m['los_fraction_ray']:.1%}"
        figures.save_figure(figures.topview(world, r.arrays, title=title), out / "viz_topview.png")
        figures.save_figure(figures.timeseries(r.arrays, title=title), out / "viz_timeseries.png")
        figures.save_figure(figures.eigen_figure(r.arrays), out / "viz_eigen.png")

        w15 = lead15.world("dense", 0)
        before, mb = _run_dir(tmp, "before", w15, ControllerConfig(lead=15.0, **BEFORE), 1500)
        after, ma = _run_dir(tmp, "after", w15, lead15.config())
        runs = {
            f"straight-ahead spot (before): LOS {mb['los_fraction_ray']:.0%}, "
            f"{'reached' if mb['reached'] else 'stalled'}": before.arrays,
            f"viewpoint search + route: LOS {ma['los_fraction_ray']:.1%}, "
            f"{'reached' if ma['reached'] else 'stalled'}": after.arrays,
        }
        figures.save_figure(figures.topview_grid(w15, runs), out / "viz_topview_compare.png")

        w_nlos, _ = scenario("nlos_start", "dense", 0, forward)
        nlos, _ = _run_dir(tmp, "nlos", w_nlos, forward.config(), 400)
        clear = np.flatnonzero(nlos.arrays["los_ray"])
        cfg = VideoConfig(camera="follow", width=960, height=640)
        iio.imwrite(out / "viz_frame_blocked.png", frame_at(nlos, 0, cfg))
        iio.imwrite(out / "viz_frame_clear.png", frame_at(nlos, int(clear[0]) + 10, cfg))

        w_clutter, _ = scenario("plain", "clutter", 3, forward)
        c, mc = _run_dir(tmp, "clutter", w_clutter, forward.config())
        title = (f"clutter seed 3 (touching, overlapping cylinders): "
                 f"{'reached' if mc['reached'] else 'not reached'}, {mc['collisions']} collisions")  # fmt: skip
        figures.save_figure(
            figures.topview(w_clutter, c.arrays, title=title), out / "viz_clutter.png"
        )
        _web_pictures(tmp, out)
    print(f"wrote the docs' pictures to {out}")
    return 0


def _web_pictures(tmp: Path, out: Path) -> None:
    """The web viewer and the follow camera on Fig. 8 with a sudden occluder, at recovery."""
    fig8 = MISSIONS["fig8"]
    w, _ = scenario("sudden_occluder", "dense", 0, fig8)
    r, _ = _run_dir(tmp, "fig8_occluder", w, fig8.config())
    clear = r.arrays["los_ray"]
    appear = round(float(w.motions[0].appear) / float(r.arrays["t"][1] - r.arrays["t"][0]))
    lost = appear + int(np.argmax(~clear[appear:]))
    back = lost + int(np.argmax(clear[lost:]))
    cfg = VideoConfig(camera="follow", width=960, height=640)
    iio.imwrite(out / "viz_frame_occluder.png", frame_at(r, back, cfg))
    from mjlos.viz.rerun_log import save_recording
    from mjlos.viz.web import WebViewer, find_browser, screenshot

    if find_browser() is None:
        print("viz_web.png skipped: no Chromium (Debian: apt-get install chromium)")
        return
    rrd = save_recording(r, tmp / "fig8_occluder.rrd", focus_step=back)
    with WebViewer(rrd) as viewer:
        screenshot(viewer.url, out / "viz_web.png", step=back)


if __name__ == "__main__":
    raise SystemExit(main())
