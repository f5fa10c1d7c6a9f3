"""``mjlos run``: an episode (or a study over seeds) of a method in a world, with its metrics.

With no arguments: the proposed controller, dense preset, seed 0, kinematic MuJoCo fidelity
through the dm_control task, LOS checked by ``mj_ray``; results in
``runs/dense_s0_proposed_kinematic/``: ``world.xml`` (the exact MJCF simulated),
``scenario.json`` (loadable with ``--scenario``), ``trajectory.npz`` and ``metrics.json``, each
written atomically. ``--fidelity rollout`` is the pure kinematic rollout (no MuJoCo).
``--seeds A-B`` runs a study (rows, summary, failures with causes); with ``--out`` every finished
seed is appended to ``results.jsonl`` at once and a rerun with the same options resumes.
A default folder is never shared by two different runs (a ``-2``, ``-3`` … suffix) and no
output is written over the input scenario.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mjlos import checks
from mjlos.core.scenarios import KINDS, scenario, scenario_noise
from mjlos.core.world import World
from mjlos.errors import InputError
from mjlos.experiments.runfolder import load_run, run_files
from mjlos.experiments.study import (
    FIDELITIES,
    RunOptions,
    default_folder,
    output_clash,
    run,
    run_study,
    save,
)
from mjlos.io import check_output, ensure_writable_dir
from mjlos.tools import relay
from mjlos.tools.common import (
    add_episode_args,
    ascii_int,
    check_episode_args,
    dump_json,
    header,
    mission_of,
    parse_seeds,
    print_metrics,
    row,
    summary_line,
)
from mjlos.viz.rerun_log import (
    RunLogger,
    add_rerun_args,
    check_rerun_args,
    replay_run,
    rerun_session,
    rerun_setup,
    rerun_teardown,
    rerun_wanted,
)
from mjlos.viz.video import CAMERAS, VideoConfig, render_run

KEYS = (
    "steps", "reached", "collisions", "collisions_contact", "los_fraction_ray", "los_fraction_exact",
    "los_fraction_analytic", "los_lost_longest_s", "lead_m_median", "lead_m_p10", "stalled",
    "path_length_m", "smoothness_deg_uav", "smoothness_deg_ugv", "exec_time_s", "step_time_ms_mean",
    "step_time_ms_p95", "cost_per_meter_ms_per_m", "min_clearance_m_uav", "min_clearance_m_ugv",
    "accel_max_m_s2_uav", "jerk_m_s3_uav_p95", "tracking_error_m_s_uav", "tracking_error_m_s_ugv",
)  # fmt: skip
ROW = ("seed", "steps", "reached", "collisions", "collisions_contact", "los_fraction_exact",
       "los_fraction_ray", "lead_m_median", "stalled", "min_clearance_m_uav", "min_clearance_m_ugv",
       "path_length_m", "tracking_error_m_s_uav", "step_time_ms_mean")  # fmt: skip


def build_parser(prog: str = "mjlos run", fidelity: str = "kinematic") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_episode_args(p)
    p.add_argument("--fidelity", choices=FIDELITIES, default=fidelity)
    p.add_argument(
        "--stop-on-collision", action="store_true", help="end the episode at the first contact"
    )
    p.add_argument(
        "--out", help="output folder (default runs/<preset>_s<seed>_<method>_<fidelity>)"
    )
    p.add_argument("--kind", choices=KINDS, default="plain",
                   help="scenario kind (default plain; docs/robustness.md)")  # fmt: skip
    p.add_argument("--relays", type=int, default=0, help="relay UAVs between the rover and the "
                   "scout (0-4; default 0: the single link). With K >= 1 the relay chain "
                   "(docs/relay.md) runs on the bare physics, a row per seed; --video and Rerun "
                   "for one episode; no run folder (--out) yet")  # fmt: skip
    p.add_argument("--noise", type=float, default=0.0,
                   help="localisation noise the controller sees, std per axis [m] (default 0)")  # fmt: skip
    v = p.add_argument_group("video (one episode): an H.264 mp4 rendered offscreen after the run")
    v.add_argument("--video", metavar="FILE.mp4", help="write the episode's video here")
    v.add_argument("--video-camera", choices=CAMERAS, default=VideoConfig.camera)
    v.add_argument(
        "--video-size",
        default="640x480",
        help="WxH pixels (default 640x480; 320x240 saves only 12 %%: 37 vs 42 ms a frame)",
    )
    v.add_argument(
        "--video-stride",
        type=ascii_int,
        default=1,
        help="control steps per frame (default 1: the default run's 579 frames in 24 s "
        "here); the cost follows the frames",
    )
    v.add_argument(
        "--video-shadows",
        action="store_true",
        help="2.6x slower a frame on Mesa's CPU renderer: 108 vs 42 ms at 640x480",
    )
    r = p.add_argument_group(
        "Rerun (one episode): --save writes the recording after the run, the live sinks stream "
        "every step"
    )
    add_rerun_args(r)
    return p


def parse(
    argv: list[str] | None = None, prog: str = "mjlos run", fidelity: str = "kinematic"
) -> argparse.Namespace:
    """The options, checked, without running anything: adds ``mission``, ``options`` (the
    :class:`~mjlos.experiments.study.RunOptions`) and ``seed_list`` (lazy; ``None`` for one episode).
    Raises :class:`InputError` (or argparse's ``SystemExit(2)``)."""
    args = build_parser(prog, fidelity).parse_args(argv)
    check_episode_args(args)
    if args.out is not None and not args.out.strip():
        raise InputError("--out: expected a folder, got ''")
    if args.out is not None and args.scenario is not None:
        clash = output_clash(args.out, args.scenario)
        if clash:
            raise InputError(
                f"--out: {args.out!r} would write {clash} over the input scenario; choose another folder"
            )
    args.mission = mission_of(args)
    noise = max(checks.noise(args.noise, "--noise"), scenario_noise(args.kind))
    args.options = RunOptions(
        method=args.method,
        fidelity=args.fidelity,
        max_steps=args.max_steps,
        stop_on_collision=args.stop_on_collision,
        config=args.mission.config(preset=None if args.scenario else args.preset),
        noise=noise,
    )
    args.seed_list = parse_seeds(args.seeds) if args.seeds is not None else None
    if args.kind != "plain" and args.scenario:
        raise InputError("--kind: a scenario file is its own kind; drop --kind or --scenario")
    args.video_config = None
    if args.video is not None:
        if args.seed_list is not None:
            raise InputError("--video: one episode only (drop --seeds)")
        try:
            w, h = (int(x) for x in args.video_size.lower().split("x"))
        except ValueError:
            raise InputError(f"--video-size: expected WxH, got {args.video_size!r}") from None
        args.video_config = VideoConfig(
            camera=args.video_camera, width=w, height=h, stride=args.video_stride,
            shadows=args.video_shadows,
        )  # fmt: skip
    if rerun_wanted(args) and args.seed_list is not None:
        raise InputError("Rerun: one episode only (drop --seeds), or replay a saved run")
    check_rerun_args(args)
    relay.check_run_args(args)
    check_outputs(args, args.out)  # without --out, again once the default folder is claimed
    return args


def check_outputs(args: argparse.Namespace, folder: str | Path | None) -> None:
    """``--save`` and ``--video``: the right kind of file in a folder that takes it, and never the
    input scenario, the run folder ``folder`` or one of its files, or each other."""
    protected: dict = {}
    if args.scenario:
        protected[Path(args.scenario)] = "the input scenario (--scenario)"
    pending = []
    if folder is not None:
        protected.update(run_files(folder, "the run folder"))
        pending.append(folder)  # made (and checked) before anything is written there
    if args.save is not None:
        check_output(args.save, "--save", ".rrd", protected, pending)
        protected[Path(args.save)] = "the --save recording"
    if args.video is not None:
        check_output(args.video, "--video", ".mp4", protected, pending)


def main(
    argv: list[str] | None = None, prog: str = "mjlos run", fidelity: str = "kinematic"
) -> int:
    args = parse(argv, prog, fidelity)
    mission, opts = args.mission, args.options
    if args.relays:
        return relay.run_relays(args)
    if args.seed_list is None:
        if args.scenario:
            world = World.load(args.scenario).validate(0.0)
            tag = Path(args.scenario).stem
        else:
            world = scenario(args.kind, args.preset, args.seed, mission)[0]
            kind = "" if args.kind == "plain" else f"_{args.kind}"
            tag = f"{world.preset}{kind}_s{world.seed}"
        folder = args.out or default_folder(world, opts, tag, input_path=args.scenario)
        if args.out is None:
            check_outputs(args, folder)  # a link into the default folder, known only now
        out = ensure_writable_dir(folder)
        live = rerun_wanted(args) and not args.save  # --save: one sink (check_rerun_args)
        rec = rerun_setup(args, world) if live else None
        logger = RunLogger(rec, max_latency=0.25) if rec is not None else None
        try:
            if logger is not None:
                logger.log_world(world)
            ep = run(world, opts, logger.on_step(opts.config.dt) if logger is not None else None)
            save(ep, out)
            # the run as saved, read once for what shows it (recording, replay, video)
            wanted = logger is not None or rerun_wanted(args) or args.video_config is not None
            saved = load_run(out) if wanted else None
            if logger is not None:
                logger.flush()
                logger.log_properties(saved.properties())
        finally:
            rerun_teardown(args, rec)
        if rerun_wanted(args) and not live:  # --save: the whole run at once, after it
            with rerun_session(args, world) as rec:
                replay_run(saved, rec)
        if args.video_config is not None:
            render_run(
                saved, args.video, args.video_config, progress=not args.json, option="--video"
            )
        m = ep.metrics
        if args.json:
            print(dump_json(m))
            return 0
        verdict = "reached both goals" if m["reached"] else "did NOT reach both goals"
        print(
            f"{args.method} on {m['preset']} seed {m['seed']}, {args.fidelity}, {_mission_line(mission)}: {verdict}"
        )
        print_metrics(m, KEYS)
        files = "scenario.json, trajectory.npz, metrics.json"
        print(f"  wrote {out}/{{{'world.xml, ' if args.fidelity != 'rollout' else ''}{files}}}")
        if args.save:
            print(f"  wrote {args.save} (Rerun recording; open it with: rerun {args.save})")
        if args.video:
            print(f"  wrote {args.video}")
        return 0

    out = ensure_writable_dir(args.out) if args.out else None
    keys = (
        ROW
        if args.fidelity != "rollout"
        else tuple(k for k in ROW if "contact" not in k and "ray" not in k)
    )
    kept = []

    def title(first: dict) -> None:  # printed with the first row: a refused study prints alone
        nonlocal keys
        if first.get("route_lead_m_median") is not None:  # a route that doubles back (a canyon)
            keys = tuple("route_lead_m_median" if k == "lead_m_median" else k for k in keys)
        print(
            f"{args.method} on {args.preset}, seeds {args.seeds}, {args.fidelity}, {_mission_line(mission)}"
        )
        print(header(keys))

    def on_row(r: dict, reused: bool) -> None:
        if not args.json:
            if not kept:
                title(r)
            print(row(r, keys) + ("  (kept)" if reused else ""), flush=True)
        kept.append(reused)

    rows = run_study(
        args.seed_list, lambda s: scenario(args.kind, args.preset, s, mission)[0], opts, out, on_row,
        setup={"preset": args.preset, "kind": args.kind, "mission": mission},
    )  # fmt: skip
    if args.json:
        print(dump_json(rows))
        return 0
    if not kept:
        title()
    if any(kept):
        print(f"{sum(kept)} of {len(rows)} rows kept from {out}/results.jsonl (same options)")
    print(summary_line(rows))
    for r in rows:
        if r.get("failure"):
            print(f"  seed {r['seed']}: {r['failure']}")
    return 0


def _mission_line(m) -> str:
    return f"mission {m.name} (lead {m.lead:g} m, altitude {m.altitude:.4g} m, d_d {m.d_d:.4g} m)"
