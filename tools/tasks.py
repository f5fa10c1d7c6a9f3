"""``mjlos tasks``: the task registry (mjlos.tasks.registry): the README's table, or the names.

``mjlos tasks`` prints the table (Markdown, as the README has it); ``--names`` every task's
dm_control name, its Gymnasium id and whether it has a PettingZoo view, one per line, filtered by
``--preset``, ``--kind``, ``--fidelity``.
"""

from __future__ import annotations

import argparse

from mjlos.tasks.registry import REGISTRY, markdown_table


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="mjlos tasks", description=__doc__.split("\n\n")[0])
    p.add_argument("--names", action="store_true", help="one task per line instead of the table")
    p.add_argument("--preset", help="only this preset's tasks")
    p.add_argument("--kind", help="only this scenario kind's tasks")
    p.add_argument("--fidelity", choices=("kinematic", "dynamic"), help="only this fidelity")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    if not args.names:
        print(markdown_table(), end="")
        return 0
    for e in REGISTRY.values():
        if any(v is not None and getattr(e, k) != v for k, v in
               (("preset", args.preset), ("kind", args.kind), ("fidelity", args.fidelity))):  # fmt: skip
            continue
        views = " pettingzoo" if e.pettingzoo else ""
        print(f"{e.name}  {e.gym_id or '-'}{views}")
    return 0
