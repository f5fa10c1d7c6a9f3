"""What a world allows a relay chain, before any controller runs: the library behind ``mjlos bound``.

For rover positions every ``step`` m along the world's route (a canyon's centreline, in
``world.meta``), by exact segment tests (:mod:`mjlos.core.visibility`):

- the **single-link bound**: the share of positions where some scout spot at the target lead
  along the route (across the street, at any height up to the ceiling) sees the rover;
- the **fewest relays** at each position: a breadth-first search of the visibility graph over
  relay spots (in the streets, 3 across, at 3 heights up to the ceiling, every ``relay_step``
  along the route as far as ``max_relays`` hops can reach), whose edges are clear links no
  longer than ``relay_range`` horizontally, the radio's range per hop
  (:func:`mjlos.core.visibility.relay_hops`);
- the **two-hop bound**: the share of positions needing at most one relay.

The rover's point is on the ground (z = 0), as the LOS link is everywhere in mjlos. The spots'
lateral offsets stay ``clearance`` inside the street's walls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjlos.core.visibility import arc_lengths, relay_hops, single_link, spots_along
from mjlos.core.world import World
from mjlos.errors import InputError

__all__ = ["BoundSpec", "position_relays", "world_bounds"]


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
    max_relays: int = 3  # the search for the fewest relays gives up beyond this

    def __post_init__(self) -> None:
        for name in ("lead", "step", "clearance", "relay_range", "relay_step"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= 1e4:
                raise InputError(f"BoundSpec.{name}: expected a number in (0, 10000], got {v!r}")
        for name in ("lateral_spots", "height_spots", "max_relays"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 64:
                raise InputError(f"BoundSpec.{name}: expected an integer in [1, 64], got {v!r}")


def world_bounds(world: World, spec: BoundSpec | None = None) -> dict:
    """``{"single_link", "two_hop", "relays", "positions"}`` of ``world`` (a canyon: its
    ``meta`` holds the centreline, the street's half width and the ceiling): the shares in
    [0, 1], and ``relays[n]`` the share of positions whose fewest relays is ``n`` (the last
    entry: more than ``max_relays``)."""
    spec = spec if spec is not None else BoundSpec()
    _, hops = position_relays(world, spec)
    relays = np.bincount(hops, minlength=spec.max_relays + 2)[: spec.max_relays + 2] / len(hops)
    return {"single_link": float(np.mean(hops == 0)), "two_hop": float(np.mean(hops <= 1)),
            "relays": relays.tolist(), "positions": len(hops)}  # fmt: skip


def position_relays(world: World, spec: BoundSpec) -> tuple[np.ndarray, np.ndarray]:
    """``(rover (P, 3), hops (P,))``: the rover positions along the route and the fewest relays
    at each (0: the single link holds; ``max_relays + 1``: more than that)."""
    meta = world.meta
    if "centerline" not in meta or "ceiling" not in meta.get("config", {}):
        raise InputError(
            f"world {world.preset!r}: no route centreline and ceiling in its meta (a canyon "
            "world has them: --preset canyon)"
        )
    line = np.asarray(meta["centerline"], dtype=float)
    ceiling = float(meta["config"]["ceiling"])
    half = float(meta["config"]["half_width"]) - spec.clearance
    if half < 0:
        raise InputError(
            f"BoundSpec.clearance: wider than the street's half width, got {spec.clearance}"
        )
    lateral = np.linspace(-half, half, spec.lateral_spots) if spec.lateral_spots > 1 else [0.0]
    heights = np.linspace(5.0, ceiling, spec.height_spots) if spec.height_spots > 1 else [ceiling]
    tab = np.ascontiguousarray(world.obstacles.table())
    s = np.arange(0.0, arc_lengths(line)[-1] + 1e-9, spec.step)
    rover = spots_along(line, s, [0.0], [0.0])[:, 0, :]
    scout = spots_along(line, s + spec.lead, lateral, heights)
    single = np.empty(len(s), dtype=np.bool_)
    single_link(rover, scout, tab, single)
    reach = spec.max_relays * spec.relay_range  # no chain of max_relays hops leaves this window
    offsets = np.arange(np.ceil(-reach / spec.relay_step),
                        np.floor((spec.lead + reach) / spec.relay_step) + 1) * spec.relay_step  # fmt: skip
    across = lateral[:: max(1, len(lateral) // 3)]
    hops = np.zeros(len(s), dtype=np.int64)
    for k in np.flatnonzero(~single):
        relay = spots_along(line, s[k] + offsets, across, heights[1:]).reshape(-1, 3)
        hops[k] = relay_hops(rover[k], np.ascontiguousarray(relay), np.ascontiguousarray(scout[k]),
                             tab, spec.relay_range, spec.max_relays)  # fmt: skip
    return rover, hops
