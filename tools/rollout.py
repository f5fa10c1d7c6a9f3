"""``mjlos rollout``: ``mjlos run --fidelity rollout``, the pure kinematic rollout (no MuJoCo).

``x ← x + v Δt`` from the world's starts; every option of ``mjlos run`` applies.
"""

from __future__ import annotations

import argparse

from mjlos.tools import run


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    return run.parse(argv, prog="mjlos rollout", fidelity="rollout")


def main(argv: list[str] | None = None) -> int:
    return run.main(argv, prog="mjlos rollout", fidelity="rollout")
