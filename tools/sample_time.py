"""``sample_world``'s time at the scale sizes, for one checkout or several side by side.

``python tools/sample_time.py [ROOT ...] [--rounds 3]`` times ``sample_world(cfg, 0)`` for the
``dense``-density worlds of 2 880 and 11 520 cylinders (the issue-17 bars: 100 and 500 ms) with
mjlos imported from each checkout ``ROOT`` (default: this one), in a fresh process per round,
the checkouts alternating, and prints each one's fastest thread CPU time and its ratio to the
first checkout's. A checkout's numba cache is warmed by a first, untimed call in each process.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mjlos.tools.checkouts import alternate

SIZES = ((2880, 800.0), (11520, 1600.0))  # two of mjlos.experiments.scale.SIZES: the bars'
_CHILD = """
import json, sys, time
sys.path.insert(0, {root!r})
import mjlos.core.world as W
assert W.__file__.startswith({root!r}), W.__file__
from mjlos.core.world import sample_world
from mjlos.experiments.scale import city_world_config
out = {{}}
for n, side in {sizes!r}:
    cfg = city_world_config(n, side)
    sample_world(cfg, 0)  # compiled or loaded from the cache: not timed
    t0 = time.thread_time()
    sample_world(cfg, 0)
    out[n] = (time.thread_time() - t0) * 1e3
print(json.dumps(out))
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("roots", nargs="*", default=[str(Path(__file__).resolve().parents[1])])
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args(argv)
    roots = [str(Path(r).resolve()) for r in a.roots]
    runs = alternate(roots, a.rounds, lambda r: _CHILD.format(root=r, sizes=SIZES))
    best = {r: {n: min(run[n] for run in runs[r]) for n in runs[r][0]} for r in roots}
    for r in roots:
        cells = ", ".join(f"{n} cylinders {ms:.0f} ms ({ms / best[roots[0]][n]:.2f}x)"
                          for n, ms in best[r].items())  # fmt: skip
        print(f"{r}: {cells}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
