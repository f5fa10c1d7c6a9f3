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
  Chromium or playwright is missing;
- ``scale.png``: the cost against the world's size, from ``docs/data/scale.json``
  (:func:`scale_picture`);
- ``canyon.png``: canyon seed 0 and where a relay is needed (:func:`canyon_picture`);
- ``relay_chain.png``: the same world, the single link beside the relay chain (:func:`chain_picture`).
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import imageio.v2 as iio
import numpy as np
from matplotlib.figure import Figure

from mjlos.core.config import ControllerConfig
from mjlos.core.missions import MISSIONS
from mjlos.core.scenarios import scenario
from mjlos.experiments.bounds import BoundSpec, position_relays
from mjlos.experiments.episode import rollout
from mjlos.experiments.runfolder import load_run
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
    data = Path(__file__).resolve().parents[2] / "docs" / "data" / "scale.json"
    scale_picture(json.loads(data.read_text(encoding="utf-8")), out / "scale.png")
    canyon_picture(0, out / "canyon.png")
    chain_picture(0, out / "relay_chain.png")
    print(f"wrote the docs' pictures to {out}")
    return 0


_STYLE = {
    "before": ("before (29905e4): every cylinder", "#c0392b", "o"),
    "after": ("after: every cylinder (exact)", "#2471a3", "s"),
    "local": ("after: local_range 60 m", "#229954", "^"),
}


_SAMPLE_NOTE = {"local": " (mjlos bench --scale)"}


def scale_picture(data: dict, path: str | Path) -> Path:
    """``scale.png`` (docs/scale.md): the step's median and ``sample_world``'s time against N, on
    log axes, from the curves measured into ``docs/data/scale.json`` (``"before"`` and
    ``"after"``: ``python tools/scale_curve.py`` on each checkout; ``"local"``: the rows of
    ``mjlos bench --scale --json``)."""
    fig = Figure(figsize=(10.0, 4.0), dpi=110)
    ax_step, ax_sample = fig.subplots(1, 2)
    for key, (label, colour, marker) in _STYLE.items():
        rows = data.get(key) or []
        field = "local_step_us" if key == "local" else "step_us"
        steps = [(r["n"], r[field]) for r in rows if r.get(field) is not None]
        if steps:
            ax_step.plot(*zip(*steps), marker=marker, color=colour, label=label)
        if rows:
            ax_sample.plot([r["n"] for r in rows], [r["sample_ms"] for r in rows], marker=marker,
                           color=colour, label=label.split(":")[0] + _SAMPLE_NOTE.get(key, ""))  # fmt: skip
    ax_step.set(xscale="log", yscale="log", xlabel="cylinders N (the dense density)",
                ylabel="Controller.step median [µs]", title="a control step")  # fmt: skip
    ax_sample.set(xscale="log", yscale="log", xlabel="cylinders N",
                  ylabel="sample_world [ms]", title="drawing the world")  # fmt: skip
    for ax, where in ((ax_step, "upper left"), (ax_sample, "upper left")):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc=where)
    fig.suptitle(data.get("machine", ""), fontsize=7)
    fig.tight_layout()
    return figures.save_figure(fig, path, dpi=110)


_HOPS = {0: ("#27ae60", "the link holds"), 1: ("#e67e22", "one relay needed"),
         2: ("#c0392b", "two relays")}  # fmt: skip


def canyon_picture(seed: int, path: str | Path) -> Path:
    """``canyon.png`` (docs/relay.md): canyon ``seed`` from above (:func:`figures.topview` of the
    single-link controller's rollout, ``lead30``), the rover positions along the route coloured
    by the fewest relays the 30 m lead needs there (:func:`position_relays`)."""
    mission = MISSIONS["lead30"]
    world = mission.world("canyon", seed)
    rover, hops = position_relays(world, BoundSpec(lead=mission.lead))
    tr = rollout(world, mission.config())
    fig = figures.topview(world, {"t": tr.t, "x_u": tr.x_u, "x_v": tr.x_v}, n_turns=0, los_every=0,
                          title=f"canyon seed {seed}: towers 40–90 m, ceiling 30 m, scout lead 30 m")  # fmt: skip
    ax = fig.axes[0]
    for n, (colour, label) in _HOPS.items():
        at = hops == n
        if at.any():
            ax.scatter(rover[at, 0], rover[at, 1], s=6, color=colour, zorder=5,
                       label=f"rover here: {label}")  # fmt: skip
    ax.legend(fontsize=7, loc="upper right", framealpha=0.9)
    return figures.save_figure(fig, path, dpi=110)


def chain_picture(seed: int, path: str | Path, every: int = 60) -> Path:
    """``relay_chain.png`` (docs/relay.md): canyon ``seed``, ``lead30``, the single-link
    controller (K = 0, its link every 40 steps) beside the relay chain (K = 1), rollouts; on the
    chain's panel the relay's path and both links every ``every`` steps, coloured by the exact
    segment test."""
    from mjlos.core.visibility import link_clear
    from mjlos.experiments.relays import run_chain

    mission = MISSIONS["lead30"]
    world = mission.world("canyon", seed)
    cfg = mission.config(preset="canyon")
    single, chain = run_chain(world, 0, "rollout", cfg), run_chain(world, 1, "rollout", cfg)
    s, c = single.trajectory, chain.trajectory
    ms, mc = single.metrics, chain.metrics
    runs = {
        f"single link (K = 0): LOS {ms['los_chain']:.0%}, scout {ms['route_lead_m_median']:.1f} m "
        "ahead along the route": {"t": s.t, "x_u": s.x_u, "x_v": s.x_v},
        f"relay chain (K = 1): chain LOS {mc['los_chain']:.0%}, scout "
        f"{mc['route_lead_m_median']:.1f} m ahead": {"t": c.t, "x_u": c.x_u[:, -1], "x_v": c.x_v},
    }
    fig = Figure(figsize=(11.6, 5.6), layout="constrained")
    axes = fig.subplots(1, 2)
    for i, (ax, (name, arrays)) in enumerate(zip(axes, runs.items())):
        figures.topview(world, arrays, ax=ax, n_turns=0, los_every=0 if i else 40, title=name,
                        legend=False)  # fmt: skip
        ax.title.set_fontsize(9)
    ax = axes[1]
    relay = c.x_u[:, 0]
    ax.plot(relay[:, 0], relay[:, 1], color="#8e44ad", lw=1.2, label="relay", zorder=4)
    tab = world.obstacles.table()
    for k in range(0, len(c.t), every):
        nodes = [np.array([c.x_v[k, 0], c.x_v[k, 1], 0.0]), c.x_u[k, 0], c.x_u[k, 1]]
        for j in range(2):
            ok = link_clear(nodes[j + 1], nodes[j], tab)
            ax.plot([nodes[j][0], nodes[j + 1][0]], [nodes[j][1], nodes[j + 1][1]], lw=0.8,
                    color=figures.CLEAR_C if ok else figures.LOST_C, zorder=3)  # fmt: skip
    ax.legend(fontsize=7, loc="upper right", framealpha=0.9)
    return figures.save_figure(fig, path, dpi=110)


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
