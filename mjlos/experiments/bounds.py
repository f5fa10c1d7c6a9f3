"""What a world allows a relay chain, before any controller runs: the library behind ``mjlos bound``.

For rover positions every ``step`` m along the world's route (a canyon's centreline, in
``world.meta``), by exact segment tests (:mod:`mjlos.core.visibility`):

- the **single-link bound**: the share of positions where some scout spot at the target lead
  along the route (across the street, at any height up to the ceiling) sees the rover;
- the **two-hop bound**: the share where the rover is seen by such a spot, or by a relay spot
  within ``relay_range`` of it (in the streets, up to the ceiling) that sees such a spot.

The rover's point is on the ground (z = 0), as the LOS link is everywhere in mjlos. The spots'
lateral offsets stay ``clearance`` inside the street's walls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjlos.core.visibility import _arc, single_link, spots_along, two_hop
from mjlos.core.world import World
from mjlos.errors import InputError

__all__ = ["BoundSpec", "world_bounds"]


@dataclass(frozen=True)
class BoundSpec:
    """Where the bounds look. Lengths in m."""

    lead: float = 30.0  # the scout's target lead along the route (the lead30 mission's)
    step: float = 1.0  # between rover positions along the route
    clearance: float = 1.5  # spots keep this inside the street's walls (the UAV's hull + margin)
    lateral_spots: int = 5  # across the street
    height_spots: int = 4  # from 5 m to the ceiling
    relay_range: float = 40.0  # a relay within this of the rover (horizontally)
    relay_step: float = 2.0  # relay spots this far apart along the route

    def __post_init__(self) -> None:
        for name in ("lead", "step", "clearance", "relay_range", "relay_step"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= 1e4:
                raise InputError(f"BoundSpec.{name}: expected a number in (0, 10000], got {v!r}")
        for name in ("lateral_spots", "height_spots"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 64:
                raise InputError(f"BoundSpec.{name}: expected an integer in [1, 64], got {v!r}")


def world_bounds(world: World, spec: BoundSpec | None = None) -> dict:
    """``{"single_link", "two_hop", "positions"}`` of ``world`` (a canyon: its ``meta`` holds
    the centreline, the street's half width and the ceiling); the shares in [0, 1]."""
    spec = spec if spec is not None else BoundSpec()
    meta = world.meta
    if "centerline" not in meta or "ceiling" not in meta:
        raise InputError(
            f"world {world.preset!r}: no route centreline and ceiling in its meta (a canyon "
            "world has them: --preset canyon)"
        )
    line = np.asarray(meta["centerline"], dtype=float)
    ceiling = float(meta["ceiling"])
    half = float(meta["config"]["half_width"]) - spec.clearance
    if half < 0:
        raise InputError(
            f"BoundSpec.clearance: wider than the street's half width, got {spec.clearance}"
        )
    lateral = np.linspace(-half, half, spec.lateral_spots) if spec.lateral_spots > 1 else [0.0]
    heights = np.linspace(5.0, ceiling, spec.height_spots) if spec.height_spots > 1 else [ceiling]
    tab = np.ascontiguousarray(world.obstacles.table())
    s = np.arange(0.0, _arc(line)[-1] + 1e-9, spec.step)
    rover = spots_along(line, s, [0.0], [0.0])[:, 0, :]
    scout = spots_along(line, s + spec.lead, lateral, heights)
    single = np.empty(len(s), dtype=np.bool_)
    single_link(rover, scout, tab, single)
    both = single.copy()
    todo = np.flatnonzero(~single)
    if len(todo):
        offsets = np.arange(-spec.relay_range, spec.lead + spec.relay_range + 1e-9, spec.relay_step)
        relay = np.concatenate(
            [spots_along(line, s[todo] + o, lateral[:: max(1, len(lateral) // 3)], heights[1:])
             for o in offsets], axis=1)  # fmt: skip
        found = np.empty(len(todo), dtype=np.bool_)
        two_hop(np.ascontiguousarray(rover[todo]), np.ascontiguousarray(relay),
                np.ascontiguousarray(scout[todo]), tab, spec.relay_range, found)  # fmt: skip
        both[todo] = found
    return {"single_link": float(single.mean()), "two_hop": float(both.mean()),
            "positions": len(s)}  # fmt: skip
