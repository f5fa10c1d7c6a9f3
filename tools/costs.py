"""``mjlos costs``: what the guards of issue 16 cost here (:mod:`mjlos.experiments.costs`): a
resume's check of a journal row against its seed's world, a journal append with its fsync, and
the controller step among the most obstacles a world may hold (20 000)."""

from __future__ import annotations

import argparse


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    return argparse.ArgumentParser(prog="mjlos costs", description=__doc__).parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    parse(argv)
    from mjlos.core.world import MAX_OBSTACLES
    from mjlos.experiments.costs import measure  # numba and MuJoCo only once the options parse

    c = measure()
    print(
        f"resume, a journal row checked against its seed's world: {c['resume_ms_per_seed']:.2f} ms a seed"
    )
    print(
        f"journal append, with its fsync:                         {c['append_ms_per_row']:.2f} ms a row"
    )
    print(
        f"controller step among {MAX_OBSTACLES} obstacles:{' ' * (18 - len(str(MAX_OBSTACLES)))}"
        f"{c['step_ms_max_obstacles']:.1f} ms"
    )
    return 0
