"""The dm_control task's step against its C-level floor, for one checkout or several side by side.

``python tools/task_time.py [ROOT ...] [--rounds 3] [--repeat 3] [--interleave]`` runs this
checkout's :func:`mjlos.experiments.scale.task_floor` (dense seed 0, the kinematic task driven by
the proposed controller, against the same controller calls with the task's substeps of
``mj_step`` and one ``mj_ray``; thread CPU time) with the rest of mjlos imported from each
checkout ``ROOT`` (default: this one), in a fresh process per round, the checkouts alternating:
older checkouts are timed by the same code. It prints each checkout's median over the rounds of
the task step, the floor and their ratio (µs), and the rounds' ratios.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from mjlos.tools.checkouts import alternate

_HERE = Path(__file__).resolve().parents[1]
_CHILD = """
import importlib.util, json, sys
sys.path.insert(0, {root!r})
import mjlos
mjlos.__path__.append({root!r})  # mjlos.tasks from the checkout's tasks/, as installed
import mjlos.tasks
assert mjlos.tasks.__file__.startswith({root!r}), mjlos.tasks.__file__
spec = importlib.util.spec_from_file_location("_task_floor", {scale!r})  # this checkout's
scale = importlib.util.module_from_spec(spec)
spec.loader.exec_module(scale)
print(json.dumps(scale.task_floor(repeat={repeat}, interleave={interleave})))
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("roots", nargs="*", default=[str(_HERE)])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=3, help="episodes per process, best kept")
    ap.add_argument("--interleave", action="store_true",
                    help="time the floor after each task step (a second controller makes its "
                    "calls), not after the episode as mjlos bench --scale does")  # fmt: skip
    a = ap.parse_args(argv)
    roots = [str(Path(r).resolve()) for r in a.roots]
    scale = str(_HERE / "mjlos" / "experiments" / "scale.py")
    rows = alternate(roots, a.rounds, lambda r: _CHILD.format(
        root=r, scale=scale, repeat=a.repeat, interleave=a.interleave))  # fmt: skip
    for r in roots:
        med = {
            k: statistics.median(x[k] for x in rows[r]) for k in ("task_us", "floor_us", "ratio")
        }
        ratios = " ".join(f"{x['ratio']:.2f}" for x in rows[r])
        print(f"{r}: task {med['task_us']:.1f} µs, floor {med['floor_us']:.1f} µs, "
              f"ratio {med['ratio']:.2f} (rounds: {ratios})")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
