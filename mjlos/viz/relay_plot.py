"""docs/img/canyon.png: the canyon from above, the route coloured by the relays it needs.

``python -m mjlos.viz.relay_plot [SEED [OUT.png]]``: canyon ``SEED`` (default 0), its towers,
the rover positions along the route coloured by the fewest relays a 30 m lead needs there
(:func:`mjlos.experiments.bounds.position_relays`), and the single-link controller's rollout
(the rover and the scout, ``lead30``) over it.
"""

from __future__ import annotations

import sys
from pathlib import Path

from matplotlib.figure import Figure
from matplotlib.patches import Circle

from mjlos.experiments.bounds import BoundSpec, position_relays
from mjlos.experiments.episode import rollout
from mjlos.experiments.missions import get_mission

__all__ = ["render"]

_HOPS = {0: ("#27ae60", "the link holds"), 1: ("#e67e22", "one relay needed"),
         2: ("#c0392b", "two relays")}  # fmt: skip


def render(seed: int, path: str | Path) -> Path:
    mission = get_mission("lead30")
    world = mission.world("canyon", seed)
    rover, hops = position_relays(world, BoundSpec(lead=mission.lead))
    tr = rollout(world, mission.config())
    fig = Figure(figsize=(8.0, 7.5), dpi=110)
    ax = fig.subplots()
    for c, r in zip(world.obstacles.centers, world.obstacles.radii):
        ax.add_patch(Circle(c[:2], r, color="#7f8c8d", lw=0))
    for n, (colour, label) in _HOPS.items():
        at = hops == n
        if at.any():
            ax.scatter(rover[at, 0], rover[at, 1], s=6, color=colour, label=f"rover here: {label}")
    ax.plot(tr.x_v[:, 0], tr.x_v[:, 1], color="#d35400", lw=1.0, label="rover (K = 0 controller)")
    ax.plot(tr.x_u[:, 0], tr.x_u[:, 1], color="#2e86c1", lw=1.0, label="scout")
    ax.set_aspect("equal")
    b = world.bounds
    ax.set(xlim=(b[0], b[1]), ylim=(b[2], b[3]), xlabel="x [m]", ylabel="y [m]",
           title=f"canyon seed {seed}: towers 40–90 m, ceiling 30 m, scout lead 30 m")  # fmt: skip
    ax.legend(fontsize=7, loc="upper right", framealpha=0.9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    return path


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    seed = int(argv[0]) if argv else 0
    out = argv[1] if len(argv) > 1 else "docs/img/canyon.png"
    print(f"wrote {render(seed, out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
