"""``mjlos relay``: the relay chain against the single link on a set of seeds (docs/relay.md).

For each seed, the chain of ``--relays`` relays (default 1), the single-link controller (K = 0)
and, with ``--baselines``, the midpoint relay, each on the same world at the same fidelity, every
link checked by exact geometry (and by ``mj_ray`` in MuJoCo). Prints a row per run with
``--verbose``, then per method: goals reached, collisions, the chain's LOS share (mean with its
95 % interval, worst seed), the scout's lead along the route, the least UAV–UAV distance.
``mjlos run --relays K`` runs the chain alone through the same code.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from contextlib import nullcontext

import numpy as np

from mjlos.core.canyon import CanyonConfig
from mjlos.core.chain import ChainConfig
from mjlos.core.missions import get_mission, needs
from mjlos.core.world import PRESETS
from mjlos.errors import InputError
from mjlos.experiments.methods import METHODS
from mjlos.experiments.relays import FIDELITIES, chain_table, run_chain
from mjlos.experiments.stats import mean_ci
from mjlos.experiments.study import parse_seeds
from mjlos.viz.chain import chain_run
from mjlos.viz.rerun_log import RunLogger, replay_run, rerun_session, rerun_wanted
from mjlos.viz.video import render_run

_CANYONS = sorted(p for p, c in PRESETS.items() if isinstance(c, CanyonConfig))


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="mjlos relay", description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", choices=sorted(PRESETS), default="canyon")
    p.add_argument("--seeds", default="0-19", help="N, A-B or a comma list (default 0-19)")
    p.add_argument("--fidelity", choices=FIDELITIES, default="rollout")
    p.add_argument("--relays", type=int, default=1, help="relays in the chain, 1 to 4 (default 1)")
    p.add_argument("--mission", help="default: the preset's own (the canyon's lead30)")
    p.add_argument("--lead", type=float, help="the scout's lead [m] (default: the mission's)")
    p.add_argument("--relay-range", type=float, default=ChainConfig().relay_range,
                   help="a hop's longest horizontal length [m] (default %(default)g)")  # fmt: skip
    p.add_argument("--leg-length", type=float,
                   help="the canyon's street length [m] (default: the preset's 40)")  # fmt: skip
    p.add_argument("--baselines", action="store_true",
                   help="also the chain baselines: the midpoint, graph and connectivity relays")  # fmt: skip
    p.add_argument("--verbose", action="store_true", help="a row per run")
    p.add_argument("--json", action="store_true", help="print JSON")
    args = p.parse_args(argv)
    args.seed_list = list(parse_seeds(args.seeds))
    if not args.seed_list:
        raise InputError("--seeds: expected at least one seed")
    if not 1 <= args.relays <= 4:
        raise InputError(f"--relays: expected an integer in [1, 4], got {args.relays}")
    args.mission_ = get_mission(args.mission or needs(args.preset).mission)
    for name in ("lead", "relay_range", "leg_length"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise InputError(f"--{name.replace('_', '-')}: expected a number > 0, got {v}")
    if args.leg_length is not None and args.preset not in _CANYONS:
        raise InputError(f"--leg-length: a canyon's, not the {args.preset} preset's")
    return args


def methods(relays: int, baselines: bool, **chain) -> dict[str, tuple[int, ChainConfig]]:
    """The runs compared: name -> (relays, chain settings; ``chain`` more of them)."""
    out = {f"chain K={relays}": (relays, ChainConfig(relays=relays, **chain)),
           "single K=0": (0, None)}  # fmt: skip
    if baselines:
        for placement in ("midpoint", "graph", "connectivity"):
            c = ChainConfig(relays=relays, placement=placement, **chain)
            out[f"{placement} K={relays}"] = (relays, c)
    return out


def _ci_text(lo: float | None, hi: float | None) -> str:
    """``[lo, hi]`` in per cent, or ``[—]`` where one run gives no interval."""
    return "[—]" if lo is None else f"[{100 * lo:.2f}, {100 * hi:.2f}]"


def summary(rows: list[dict]) -> dict:
    """The means and extremes of one method's rows."""
    los = [r["los_chain"] for r in rows]
    ci = mean_ci(los)  # (its ends None for a single run)
    leads = [r["route_lead_m_median"] for r in rows if r["route_lead_m_median"] is not None]
    seps = [r["min_separation_m"] for r in rows if r["min_separation_m"] is not None]
    worst = min(rows, key=lambda r: r["los_chain"])
    return {
        "runs": len(rows),
        "reached": sum(r["reached"] for r in rows),
        "collisions": sum(r["collisions"] for r in rows),
        "los_chain_mean": float(np.mean(los)),
        "los_chain_ci": [ci.lo, ci.hi],
        "los_chain_worst": worst["los_chain"],
        "worst_seed": worst["seed"],
        "route_lead_median": float(np.median(leads)) if leads else None,
        "min_separation_m": min(seps) if seps else None,
        "step_ms_median": float(np.median([r["compute_time_ms_median"] for r in rows])),
    }


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    mission = args.mission_
    cfg = mission.config(preset=args.preset)
    if args.lead is not None:
        cfg = dataclasses.replace(cfg, lead=args.lead)
    shape = {} if args.leg_length is None else {"leg_length": args.leg_length}
    results: dict[str, list[dict]] = {}
    runs = methods(args.relays, args.baselines, relay_range=args.relay_range)
    for name, (k, chain) in runs.items():
        rows = results.setdefault(name, [])
        for s in args.seed_list:
            m = run_chain(mission.world(args.preset, s, **shape), k, args.fidelity, cfg, chain,
                          max_steps=needs(args.preset).max_steps).metrics  # fmt: skip
            rows.append({"method": name, **m})
    sums = {name: summary(rows) for name, rows in results.items()}
    if args.json:
        print(json.dumps({"summary": sums, "rows": results}, indent=1, default=float))
        return 0
    print(f"{args.preset}{'' if not shape else f' (streets {args.leg_length:g} m)'}, seeds "
          f"{args.seeds} ({len(args.seed_list)}), {args.fidelity}, mission {mission.name} (lead "
          f"{cfg.lead:g} m at {cfg.altitude:g} m), range {args.relay_range:g} m")  # fmt: skip
    if args.verbose:
        for name, rows in results.items():
            print(f"\n{name}\n{chain_table(rows)}")
        print()
    print(f"{'method':<16} {'reached':>8} {'coll.':>6} {'chain LOS mean [95% CI]':>26} "
          f"{'worst (seed)':>15} {'lead→':>6} {'min sep':>8} {'step ms':>8}")  # fmt: skip
    for name, s in sums.items():
        lo, hi = s["los_chain_ci"]
        lead = "—" if s["route_lead_median"] is None else f"{s['route_lead_median']:.1f}"
        sep = "—" if s["min_separation_m"] is None else f"{s['min_separation_m']:.2f}"
        print(f"{name:<16} {s['reached']:>4}/{s['runs']:<3} {s['collisions']:>6} "
              f"{100 * s['los_chain_mean']:>8.2f} % {_ci_text(lo, hi):>16} "
              f"{100 * s['los_chain_worst']:>7.1f} % ({s['worst_seed']:>3}) {lead:>6} {sep:>8} "
              f"{s['step_ms_median']:>8.3f}")  # fmt: skip
    return 0


def run_relays(args: argparse.Namespace) -> int:
    """``mjlos run --relays K``: the chain alone on ``args``' preset and seeds (its
    :class:`~mjlos.experiments.study.RunOptions` for the mission's config and the fidelity).
    One episode can be shown as a single link's is (docs/viz.md, "Chain runs"): ``--video``
    and ``--save`` after the run (:func:`~mjlos.viz.chain.chain_run`), the live Rerun sinks
    every step as it runs."""
    seeds = args.seed_list if args.seed_list is not None else [args.seed]
    chain = ChainConfig(relays=args.relays)
    live = rerun_wanted(args) and not args.save  # --save: one sink (check_rerun_args)
    shown = rerun_wanted(args) or args.video_config is not None
    rows = []
    for s in seeds:
        world = args.mission.world(args.preset, s)
        session = rerun_session(args, world, relays=args.relays) if live else nullcontext()
        with session as rec:
            logger = None if rec is None else RunLogger(rec, max_latency=0.25, relays=args.relays)
            if logger is not None:
                logger.log_world(world)
            on_step = None if logger is None else logger.on_step(args.options.config.dt)
            ep = run_chain(world, args.relays, args.fidelity, args.options.config, chain,
                           max_steps=args.max_steps, on_step=on_step)  # fmt: skip
            run = chain_run(ep, world, chain) if shown else None
            if logger is not None:
                logger.flush()
                logger.log_properties(run.properties())
        if args.save:  # the whole episode at once, after it, as mjlos replay sends a run
            with rerun_session(args, world, relays=args.relays) as rec:
                replay_run(run, rec)
        if args.video_config is not None:
            render_run(run, args.video, args.video_config, progress=not args.json, option="--video")
        m = ep.metrics
        rows.append(m)
        if not args.json:
            print(chain_table([m]).splitlines()[-1] if rows[1:] else chain_table([m]), flush=True)
            if args.save:
                print(f"  wrote {args.save} (Rerun recording; open it with: rerun {args.save})")
            if args.video:
                print(f"  wrote {args.video}")
    if args.json:
        print(json.dumps(rows if args.seed_list is not None else rows[0], indent=1, default=float))
    elif len(rows) > 1:
        s = summary(rows)
        lo, hi = s["los_chain_ci"]
        print(f"{s['reached']}/{s['runs']} reached, {s['collisions']} collisions, chain LOS "
              f"{100 * s['los_chain_mean']:.2f} % {_ci_text(lo, hi)}, worst "
              f"{100 * s['los_chain_worst']:.1f} % (seed {s['worst_seed']})")  # fmt: skip
    return 0


def check_run_args(args: argparse.Namespace) -> None:
    """What ``mjlos run --relays K`` does not (yet) take: :class:`InputError` naming it."""
    if not 0 <= args.relays <= 4:
        raise InputError(f"--relays: expected an integer in [0, 4], got {args.relays}")
    if not args.relays:
        if METHODS[args.method].chain is not None:  # its rows are a chain's, not a single link's
            raise InputError(
                f"--method {args.method}: a relay chain's method, not a single link's; run the "
                "chain with --relays K (the default method) or compare the chain methods with "
                "mjlos relay --baselines (docs/relay.md)"
            )
        return
    unsupported = {
        "--method": args.method != "proposed", "--scenario": args.scenario is not None,
        "--kind": args.kind != "plain", "--noise": bool(args.options.noise),
        "--out": args.out is not None, "--stop-on-collision": args.options.stop_on_collision,
    }  # fmt: skip
    for flag, given in unsupported.items():
        if given:
            raise InputError(f"{flag}: not available with --relays {args.relays} yet")


if __name__ == "__main__":
    raise SystemExit(main())
