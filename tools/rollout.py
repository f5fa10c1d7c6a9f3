"""``mjlos rollout``: ``mjlos run --fidelity rollout``, the pure kinematic rollout (no MuJoCo).

``x ← x + v Δt`` from the world's starts; every option of ``mjlos run`` applies.
"""

from __future__ import annotations

from mjlos.tools import run


def main(argv: list[str] | None = None) -> int:
    return run.main(argv, prog="mjlos rollout", fidelity="rollout")
