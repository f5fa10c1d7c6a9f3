"""Argument parsing and printing shared by the command-line tools (no library logic here)."""

from __future__ import annotations

import argparse
import dataclasses
import json

from mjlos import checks
from mjlos.core.missions import MISSIONS, Mission, get_mission, needs
from mjlos.core.world import PRESETS
from mjlos.errors import InputError
from mjlos.experiments.methods import METHODS
from mjlos.experiments.study import parse_seeds

# (metrics key, column width, format spec, label); "step µs" shows step_time_ms_mean × 1000.
COLUMNS = (
    ("seed", 5, "", "seed"),
    ("steps", 6, "", "steps"),
    ("reached", 7, "", "reached"),
    ("collisions", 5, "", "coll"),
    ("collisions_contact", 7, "", "contact"),
    ("los_fraction_exact", 7, ".4f", "LOS"),
    ("los_fraction_ray", 7, ".4f", "LOSray"),
    ("lead_m_median", 6, ".1f", "lead"),
    ("route_lead_m_median", 6, ".1f", "lead→"),  # along the route (a canyon's)
    ("stalled", 7, "", "stalled"),
    ("min_clearance_m_uav", 7, ".2f", "clr_u"),
    ("min_clearance_m_ugv", 7, ".2f", "clr_v"),
    ("path_length_m", 8, ".1f", "L [m]"),
    ("tracking_error_m_s_uav", 7, ".3f", "track_u"),
    ("step_time_ms_mean", 8, ".1f", "step µs"),
)


def int_option(value, option: str) -> int:
    """An integer option parsed as text (argparse's ``type=int`` would take "٣" or "1_000"):
    ASCII digits only, else an :class:`InputError` naming ``option``; an int passes through."""
    return checks.ascii_int(value, option) if isinstance(value, str) else value


def ascii_int(text: str) -> int:
    """argparse ``type=`` for an integer option: ASCII digits only (``int`` would take "٣" or
    "1_000"); anything else is argparse's usage error naming the option."""
    try:
        return checks.ascii_int(text, "value")
    except InputError as e:
        raise argparse.ArgumentTypeError(str(e).removeprefix("value: ")) from None


def add_episode_args(p: argparse.ArgumentParser) -> None:
    """The options ``mjlos run`` and ``mjlos rollout`` share."""
    p.add_argument("--preset", choices=sorted(PRESETS), help="world preset (default dense)")
    p.add_argument("--seed", help="world seed (default 0)")
    p.add_argument("--seeds", help="a study over seeds: N, A-B or a comma list (instead of --seed)")
    p.add_argument(
        "--scenario", help="a World JSON file instead of a preset and seed (at most 16 MiB)"
    )
    p.add_argument("--method", choices=tuple(METHODS), default="proposed")
    p.add_argument(
        "--mission", choices=tuple(MISSIONS),
        help="lead, altitude and UAV start (default forward: 10 m ahead at 20 m; the canyon's "
        "lead30)",
    )  # fmt: skip
    p.add_argument(
        "--lead", type=float, help="target horizontal lead [m] (overrides the mission's)"
    )
    p.add_argument(
        "--altitude", type=float, help="UAV cruise altitude [m] (overrides the mission's)"
    )
    p.add_argument(
        "--max-steps",
        help=f"episode limit (default 4000, Section 3.3; city: 10000; at most {checks.MAX_STEPS})",
    )
    p.add_argument("--json", action="store_true", help="print metrics as JSON")


def mission_of(args) -> Mission:
    """The ``--mission`` (default: the preset's own, else ``forward``), with ``--lead`` and
    ``--altitude`` applied."""
    m = get_mission(args.mission or needs(args.preset).mission)
    changes = {k: getattr(args, k) for k in ("lead", "altitude") if getattr(args, k) is not None}
    if changes:
        m = dataclasses.replace(m, name=f"{m.name}*", **changes)
    return m


def check_episode_args(args) -> None:
    """Refuse what :func:`add_episode_args` parsed but would ignore or misread (an
    :class:`InputError` naming the options); fill in the defaults of ``--preset`` and ``--seed``."""
    if args.scenario is not None:
        if not args.scenario.strip():
            raise InputError("--scenario: expected a scenario file, got ''")
        given = [o for o, v in (("--seeds", args.seeds), ("--seed", args.seed),
                                ("--preset", args.preset)) if v is not None]  # fmt: skip
        if given:
            raise InputError(
                f"{given[0]}: cannot be combined with --scenario (a scenario file is one world; "
                "a study over seeds needs --preset)"
            )
    if args.seeds is not None and args.seed is not None:
        raise InputError("--seed: cannot be combined with --seeds (use one of them)")
    if args.seed is not None:
        args.seed = checks.world_seed(int_option(args.seed, "--seed"), "--seed")
    if args.max_steps is None:
        args.max_steps = needs(args.preset).max_steps
    args.max_steps = checks.max_steps(int_option(args.max_steps, "--max-steps"), "--max-steps")
    args.preset = args.preset or "dense"
    args.seed = 0 if args.seed is None else args.seed


def header(keys: tuple[str, ...]) -> str:
    return " ".join(f"{label:>{w}}" for k, w, _, label in COLUMNS if k in keys)


def row(m: dict, keys: tuple[str, ...]) -> str:
    def cell(k, v):
        if k in ("reached", "stalled"):
            return "yes" if v else "no"
        if v is None:
            return "-"
        return v * 1e3 if k == "step_time_ms_mean" else v

    def fmt(k, w, spec):
        v = cell(k, m.get(k))
        return f"{v:>{w}}" if isinstance(v, str) else f"{v:>{w}{spec}}"

    return " ".join(fmt(k, w, spec) for k, w, spec, _ in COLUMNS if k in keys)


def print_metrics(m: dict, keys: tuple[str, ...]) -> None:
    for k in keys:
        v = m.get(k)
        print(f"  {k:<26} {v:.4g}" if isinstance(v, float) else f"  {k:<26} {v}")
    if m.get("failure"):
        print(f"  failure: {m['failure']}")


def summary_line(rows: list[dict]) -> str:
    """Reached, collisions, stalls, LOS and steps over a study's rows."""
    reached = [r for r in rows if r["reached"]]
    collided = sum(r["collisions"] > 0 or (r.get("collisions_contact") or 0) > 0 for r in rows)
    los = sum(r["los_fraction_exact"] for r in rows) / len(rows)
    line = (
        f"reached both goals: {len(reached)}/{len(rows)}   episodes with a collision: {collided}   "
        f"stalled: {sum(bool(r.get('stalled')) for r in rows)}   mean LOS fraction (exact): {los:.4f}"
    )
    if all(r.get("los_fraction_ray") is not None for r in rows):
        line += f"   (ray): {sum(r['los_fraction_ray'] for r in rows) / len(rows):.4f}"
    if reached:
        line += f"   mean steps (reached): {sum(r['steps'] for r in reached) / len(reached):.0f}"
    tracking = sorted(
        r["tracking_error_m_s_uav"] for r in rows if r.get("tracking_error_m_s_uav") is not None
    )
    if tracking and tracking[-1] > 0.0:
        line += f"   UAV tracking error (median of the seeds' medians): {tracking[len(tracking) // 2]:.3f} m/s"
    return line


def dump_json(obj) -> str:
    from mjlos.io import to_json

    return to_json(obj)


__all__ = [
    "add_episode_args",
    "ascii_int",
    "check_episode_args",
    "dump_json",
    "header",
    "int_option",
    "json",
    "parse_seeds",
    "print_metrics",
    "row",
    "summary_line",
]
