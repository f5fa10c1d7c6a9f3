"""``mjlos train``: the trained reference on the levels (docs/learning.md).

For each level, ARS (:mod:`mjlos.experiments.learning`) trains a linear policy from scratch
(``learned``) and a residual one on top of the modulation controller (``residual``) on the
training worlds, keeping the best scored there; then the random policy, the controller and
both trained policies are measured on the evaluation worlds (not trained on) at the task's
own episode limit: the objective ARS maximises (over that horizon), the task's return, cost,
LOS (the ray's), success and steps, mean and 95 % interval. ``--out`` keeps, as each
finishes, the policies (JSON), the training histories, every evaluation row and the table
(``reference.md``); an interrupted run keeps what it finished and ``--resume`` goes on.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import time
from pathlib import Path

from mjlos.errors import InputError
from mjlos.experiments.learning import POLICIES, ARSConfig, evaluate, objective, train
from mjlos.experiments.stats import mean_ci
from mjlos.experiments.study import parse_seeds
from mjlos.io import atomic_write_json, atomic_write_text, ensure_writable_dir
from mjlos.tasks.registry import REGISTRY
from mjlos.tools.common import ascii_int

COLUMNS = (("objective", "objective", "{:.0f}"), ("return", "return", "{:.1f}"),
           ("cost", "cost", "{:.1f}"), ("los", "LOS", "{:.3f}"), ("success", "success", "{:.2f}"),
           ("steps", "steps", "{:.0f}"))  # fmt: skip


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="mjlos train", description=__doc__.split("\n\n")[0])
    p.add_argument("--levels", default="level0_kinematic,level1_kinematic",
                   help="tasks of the registry, comma separated (default: levels 0 and 1, kinematic)")  # fmt: skip
    p.add_argument("--iterations", type=ascii_int, default=40, help="ARS iterations (default 40)")
    p.add_argument("--directions", type=ascii_int, default=8, help="ARS directions N (default 8)")
    p.add_argument("--top", type=ascii_int, default=4, help="directions kept b (default 4)")
    p.add_argument("--train-seeds", default="100-107", help="worlds trained on (default 100-107)")
    p.add_argument("--train-steps", type=ascii_int, default=1500,
                   help="a training episode's limit (default 1500)")  # fmt: skip
    p.add_argument("--eval-seeds", default="1000-1019",
                   help="worlds of the table, not trained on (default 1000-1019)")  # fmt: skip
    p.add_argument("--eval-steps", type=ascii_int, default=0,
                   help="an evaluation episode's limit (default 0: the task's own, 4000)")  # fmt: skip
    p.add_argument("--jobs", type=ascii_int, default=2, help="processes (default 2)")
    p.add_argument("--seed", type=ascii_int, default=0, help="ARS's random seed (default 0)")
    p.add_argument(
        "--out", default="runs/learning", help="folder of the results (default %(default)s)"
    )
    p.add_argument("--resume", action="store_true", help="keep what --out already has")
    args = p.parse_args(argv)
    args.level_list = [s for s in args.levels.split(",") if s]
    for name in args.level_list:
        e = REGISTRY.get(name)
        if e is None or e.relays is not None:
            raise InputError(f"--levels: {name!r} is not a single-link task of the registry")
    args.train_list = tuple(parse_seeds(args.train_seeds, "--train-seeds"))
    args.eval_list = list(parse_seeds(args.eval_seeds, "--eval-seeds"))
    if not args.eval_list:
        raise InputError("--eval-seeds: expected at least one seed")
    if set(args.train_list) & set(args.eval_list):
        raise InputError("--eval-seeds: must not include a training world")
    return args


def _summary(rows: list[dict]) -> dict:
    out = {"episodes": len(rows)}
    for key, _, _ in COLUMNS:
        m, lo, hi, _ = mean_ci([float(r[key]) for r in rows])
        out[key] = {"mean": m, "ci95": [lo, hi]}
    return out


def _cell(s: dict, fmt: str) -> str:
    lo, hi = s["ci95"]
    ci = "" if lo is None else f" [{fmt.format(lo)}, {fmt.format(hi)}]"
    return fmt.format(s["mean"]) + ci


def table(results: dict) -> str:
    """The reference table in Markdown: a row per level and policy, mean [95 % interval]."""
    head = "| task | policy | " + " | ".join(h for _, h, _ in COLUMNS) + " | training |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 3)]
    for level, per in results.items():
        for policy in POLICIES:
            if policy not in per:
                continue
            s = per[policy]["summary"]
            cells = [_cell(s[k], fmt) for k, _, fmt in COLUMNS]
            wall = per[policy].get("train_wall_s")
            lines.append(f"| {level} | {policy} | " + " | ".join(cells)
                         + f" | {'' if wall is None else f'{wall:.0f} s'} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    out = ensure_writable_dir(Path(args.out))
    path = out / "reference.json"
    results: dict = {}
    if args.resume and path.exists():
        results = json.loads(path.read_text()).get("results", {})
    meta = {
        "command": "mjlos train " + " ".join(argv if argv is not None else []),
        "machine": platform.processor() or platform.machine(),
        "eval_seeds": args.eval_list,
    }

    def save() -> None:
        atomic_write_json(path, {**meta, "results": results})
        atomic_write_text(out / "reference.md", table(results))

    from concurrent.futures import ProcessPoolExecutor

    for level in args.level_list:
        per = results.setdefault(level, {})
        steps = args.eval_steps or REGISTRY[level].max_steps
        cfg = ARSConfig(level=level, iterations=args.iterations, directions=args.directions,
                        top=args.top, train_seeds=args.train_list,
                        train_steps=args.train_steps,
                        jobs=args.jobs, seed=args.seed)  # fmt: skip
        for policy in POLICIES:
            if "summary" in per.get(policy, {}):
                print(f"{level} {policy}: kept from {path}")
                continue
            entry: dict = {}
            if policy in ("learned", "residual"):
                print(f"{level}: training the {policy} policy (ARS, {cfg.iterations} iterations)")
                t0 = time.perf_counter()
                pol, history = train(cfg, residual=policy == "residual")
                entry["train_wall_s"] = time.perf_counter() - t0
                entry["history"] = history
                entry["config"] = {k: list(v) if isinstance(v, tuple) else v
                                   for k, v in dataclasses.asdict(cfg).items()}  # fmt: skip
                atomic_write_json(out / f"{level}_{policy}.json", pol.to_json())
            else:
                pol = policy
            t0 = time.perf_counter()
            with ProcessPoolExecutor(args.jobs) as pool:
                rows = evaluate(level, pol, args.eval_list, steps, pool)
            for r in rows:  # what ARS maximises, over the evaluation's horizon
                r["objective"] = objective(r, steps, cfg.cost_weight, cfg.bonus)
            entry.update(rows=rows, summary=_summary(rows), eval_wall_s=time.perf_counter() - t0)
            per[policy] = entry
            save()
            s = entry["summary"]
            print(
                f"  {policy}: "
                + ", ".join(f"{h} {fmt.format(s[k]['mean'])}" for k, h, fmt in COLUMNS)
            )
    print()
    print(table(results), end="")
    print(f"(written: {path}, {out / 'reference.md'})")
    return 0
