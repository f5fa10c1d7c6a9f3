"""``mjlos reproduce table1|table2|table4|table5|fig6``: the paper's experiments, ours beside its values.

Each runs the paper's single-seed set-up (``--seed``, default 0: the paper's worlds are not
published) and, with ``--seeds A-B``, the same over many seeds (mean with its 95 % t-interval,
rates with Wilson intervals). Where the paper leaves the set-up open the choice made is printed
with the table (``mjlos.experiments.reproduce.CHOICES``).

- table1: velocity modulation at the turning points (peaks of angular deviation between the field
  and the command), UAV and UGV, in the efficacy set-up (10 / 8 m/s, centroid reference).
- table2: the eigenvalues at the five anchors (eq. 38) and the velocities they give.
- table4: T_exec, step time, C_m, path, smoothness and steps of the proposed method and of the
  baselines that are registered (the others are reported missing), through ``mjlos compare``.
- table5: step time against the number of anchors (N_a/2, N_a, 2 N_a).
- fig6: the eigenvalues against Φ̄ with Table 2 and the run's steps, drawn to ``--out``.
"""

from __future__ import annotations

import argparse

from mjlos.core.world import PRESETS
from mjlos.errors import InputError
from mjlos.experiments import reproduce as rp
from mjlos.experiments.backends import BACKENDS, check_backend
from mjlos.experiments.compare import fmt_rate
from mjlos.experiments.study import FIDELITIES
from mjlos.tools.common import ascii_int, dump_json, parse_seeds

MAX_SEEDS = 100_000
WHAT = ("table1", "table2", "table4", "table5", "fig6")
DECIMALS = {"exec_time_s": 4, "step_ms": 4, "cost_ms_per_m": 4, "path_m": 1, "smooth_uav_deg": 2,
            "smooth_ugv_deg": 2, "steps": 0}  # fmt: skip


def _ci(c: dict, d: int = 2, scale: float = 1.0) -> str:
    if c.get("value") is None:
        return "–"
    if c.get("lo") is None:
        return f"{scale * c['value']:.{d}f}"
    return f"{scale * c['value']:.{d}f} ± {scale * (c['hi'] - c['lo']) / 2:.{d}f}"


def _table1(r: dict) -> None:
    s = r["single"]
    print(f"Table 1, {r['setup']['preset']} seed {r['setup']['seed']}: {s['steps']} steps, "
          f"reached {s['reached']}, collision steps {s['collisions']}")  # fmt: skip
    print("| vehicle | turn | step (paper) | position [m] (paper) | v_init [m/s] (paper) | "
          "v_mod [m/s] (paper) | change % (paper, sign added) | deviation ° | ‖M^LOS f‖/‖f‖ |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for v, name in (("uav", "UAV"), ("ugv", "UGV")):
        for i, (t, p) in enumerate(zip(s["turns"][v], rp.PAPER_TABLE1[v]), 1):
            print(f"| {name} | {i} | {t['step']} ({p[1]}) | {tuple(round(x, 1) for x in t['position'])} "
                  f"({p[2]}) | {t['v_init']:.2f} ({p[3]:.2f}) | {t['v_mod']:.2f} ({p[4]:.2f}) | "
                  f"{t['change_pct']:+.1f} ({rp._signed(p):+.1f}) | {t['deviation_deg']:.1f} | "
                  f"{t['los_gain']:.3f} |")  # fmt: skip
    for v, p in r["paper_summary"].items():
        print(f"paper {v.upper()}: mean change {p['mean_change_pct']:+.1f} %, decelerating at "
              f"{100 * p['decelerating']:.0f} % of its turns")  # fmt: skip
    for v, m in r.get("many", {}).items():
        print(f"ours {v.upper()}, {m['seeds']} seeds, {m['turns']} turns: mean change "
              f"{_ci(m['change_pct'], 1)} %, decelerating at {fmt_rate(m['decelerating'])} of turns")  # fmt: skip


def _table2(r: dict) -> None:
    names = ("λ_u1", "λ_u2", "λ_u3", "λ_v1", "λ_v2")
    print("Table 2: eigenvalues at the anchors, ours (paper)")
    print("| Φ̄ | " + " | ".join(names) + " | UAV v [m/s] (paper) | UGV v [m/s] (paper) |")
    print("|---" * (len(names) + 3) + "|")
    for row in r["rows"]:
        lam = " | ".join(f"{a:.3f} ({b:.2f})" for a, b in zip(row["lambda"], row["paper_lambda"]))
        vu = ", ".join(f"{x:.2f}" for x in row["v_uav"])
        vv = ", ".join(f"{x:.2f}" for x in row["v_ugv"])
        pu = ", ".join(f"{x:.2f}" for x in row["paper_v_uav"])
        pv = ", ".join(f"{x:.2f}" for x in row["paper_v_ugv"])
        print(f"| {row['phi_bar']:g} | {lam} | ({vu}) ({pu}) | ({vv}) ({pv}) |")
    print(f"max |ours − Table 2| = {r['max_abs_diff']:.1e}")
    if "many" in r:
        m = r["many"]
        print(
            f"closed loop, {m['seeds']} seeds: steps with Φ̄ within {m['window']} of an anchor, mean speed"
        )
        for row in m["rows"]:
            print(f"  Φ̄ ≈ {row['phi_bar']:g}: {row['steps']} steps, UAV {_ci(row['speed_uav'])} m/s, "
                  f"UGV {_ci(row['speed_ugv'])} m/s")  # fmt: skip


def _table4(r: dict) -> None:
    labels = ("T_exec [s]", "step [ms]", "C_m [ms/m]", "path [m]", "smooth UAV [°]",
              "smooth UGV [°]", "steps")  # fmt: skip
    for part in ("single", "many"):
        if part not in r:
            continue
        print(f"Table 4, {'the single seed' if part == 'single' else 'many seeds (mean ± 95 % CI)'}: "
              "ours (paper)")  # fmt: skip
        print("| method | " + " | ".join(labels) + " | success | LOS exact |")
        print("|---" * (len(labels) + 3) + "|")
        for m, name in rp.TABLE4_METHODS.items():
            paper = rp.PAPER_TABLE4[m]
            if m not in r[part]:
                print(f"| {name} | " + " | ".join(f"missing ({p:g})" for p in paper) + " | – | – |")
                continue
            e = r[part][m]
            cells = [f"{_ci(e[c], DECIMALS[c])} ({p:g})" for c, p in zip(r["columns"], paper)]
            print(
                f"| {name} | "
                + " | ".join(cells)
                + f" | {fmt_rate(e['success'])} | {_ci(e['los_exact'], 4)} |"
            )
    if r["missing"]:
        print(f"not registered yet (reported missing, not faked): {', '.join(r['missing'])}")


def _table5(r: dict) -> None:
    print("Table 5: step time against the number of anchors, ours (paper) [ms]; ours without the "
          "first step, which plans the route (its time apart)")  # fmt: skip
    print("| anchors | N | mean | P95 | mean ratio to N_a | first step |")
    print("|---|---|---|---|---|---|")
    base = r["single"]["N_a"]["mean_ms"]
    pbase = r["paper"]["N_a"][0]
    for k, n in r["anchors"].items():
        s, p = r["single"][k], r["paper"][k]
        print(f"| {k} | {n} | {s['mean_ms']:.4f} ({p[0]:.3f}) | {s['p95_ms']:.4f} ({p[1]:.3f}) | "
              f"{s['mean_ms'] / base:.3f} ({p[0] / pbase:.3f}) | {s['first_ms']:.2f} |")  # fmt: skip
    for k, m in r.get("many", {}).items():
        print(f"  {k}, over seeds: mean {_ci(m['mean_ms'], 4)} ms, P95 {_ci(m['p95_ms'], 4)} ms, "
              f"ratio to N_a {_ci(m['ratio_to_N_a'], 3)}")  # fmt: skip


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """The options, checked (``args.seed_list`` added). Nothing is run or written."""
    p = argparse.ArgumentParser(prog="mjlos reproduce", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("what", choices=WHAT, metavar="WHAT", help=" | ".join(WHAT))
    p.add_argument("--preset", choices=sorted(PRESETS), default="dense", help="(default dense)")
    p.add_argument(
        "--seed", type=ascii_int, default=0, help="the single-seed set-up's seed (default 0)"
    )
    p.add_argument("--seeds", help="also over these seeds: N, A-B or a comma list")
    p.add_argument(
        "--fidelity", choices=FIDELITIES, default="rollout", help="table4 (default rollout)"
    )
    p.add_argument("--jobs", type=ascii_int, default=1, help="table4: processes (default 1)")
    p.add_argument(
        "--backend", choices=BACKENDS, default="process", help="table4 (default process)"
    )
    p.add_argument(
        "--repeat",
        type=ascii_int,
        default=3,
        help="table5: repetitions of the single seed (default 3)",
    )
    p.add_argument(
        "--out", help="fig6: the image (default runs/fig6.png); table4: the sweep folder"
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    args = p.parse_args(argv)
    if args.seed < 0:
        raise InputError(f"--seed: expected a seed >= 0, got {args.seed}")
    if not 1 <= args.repeat <= 100:
        raise InputError(f"--repeat: expected an integer >= 1 (at most 100), got {args.repeat}")
    seeds = parse_seeds(args.seeds) if args.seeds is not None else None
    if seeds is not None and len(seeds) > MAX_SEEDS:
        raise InputError(f"--seeds: at most {MAX_SEEDS} seeds, got {len(seeds)}")
    check_backend(args.backend, args.jobs)
    args.seed_list = list(seeds) if seeds is not None else None
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    seeds = args.seed_list
    if args.what == "table1":
        r = rp.table1(args.seed, seeds, args.preset)
    elif args.what == "table2":
        r = rp.table2(seeds, args.preset)
    elif args.what == "table4":
        out = args.out or f"runs/reproduce_table4_{args.preset}_{args.fidelity}"
        r = rp.table4(out, args.seed, seeds, args.preset, args.fidelity, args.jobs, args.backend)
    elif args.what == "table5":
        r = rp.table5(args.seed, seeds, args.preset, args.repeat)
    else:
        from mjlos.viz.figures import eigen_figure, save_figure  # matplotlib only here

        r = rp.fig6(args.seed, seeds, args.preset)
        r["path"] = str(save_figure(eigen_figure(r.pop("arrays")), args.out or "runs/fig6.png"))
    if args.json:
        print(dump_json(r))
        return 0
    if args.what == "fig6":
        print(f"wrote {r['path']}: eq. 38 against Φ̄, Table 2 as markers (max deviation "
              f"{r['table2']:.1e}), {r['steps']} closed-loop steps (Φ̄ up to {r['phi_bar_max']:.3f})")  # fmt: skip
        return 0
    {"table1": _table1, "table2": _table2, "table4": _table4, "table5": _table5}[args.what](r)
    print(f"set-up: {rp.CHOICES['world']}; {r.get('choice') or r['setup']['choice']}")
    return 0
