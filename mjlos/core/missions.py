"""Named missions: how far ahead the UAV scouts, how high, and where it starts (spec §7.4).

A mission fixes the target horizontal lead ``ℓ``, the cruise altitude ``z`` (so the distance
setpoint is ``d_d = hypot(ℓ, z)``, :func:`~mjlos.core.config.distance_setpoint`) and the UAV's
initial forward offset. When a mission is used it is their one source: :meth:`Mission.world`
hands them to the world sampler (the UAV's start and final goal) and :meth:`Mission.config` to
the controller. The paper's two set-ups are given by their offset and ``d_d``; their altitude
follows (it is not printed).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from mjlos.core.config import ControllerConfig, distance_setpoint
from mjlos.core.world import World, sample_world
from mjlos.errors import InputError

__all__ = [
    "MISSIONS",
    "PRESET_NEEDS",
    "Mission",
    "PresetNeeds",
    "get_mission",
    "needs",
]


@dataclass(frozen=True)
class Mission:
    name: str
    lead: float  # target horizontal lead [m]
    altitude: float  # UAV cruise altitude [m]
    start_ahead: float  # the UAV starts this far ahead of the rover [m]
    description: str = ""

    @classmethod
    def from_d_d(cls, name: str, lead: float, d_d: float, start_ahead: float, description: str):
        """The mission whose setpoint is ``d_d`` at horizontal lead ``lead``: the altitude is
        ``sqrt(d_d² − lead²)``."""
        return cls(name, lead, math.sqrt(d_d * d_d - lead * lead), start_ahead, description)

    @property
    def d_d(self) -> float:
        """The distance setpoint [m] (:func:`~mjlos.core.config.distance_setpoint`)."""
        return distance_setpoint(self.lead, self.altitude)

    def config(
        self, base: ControllerConfig | None = None, preset: str | None = None
    ) -> ControllerConfig:
        """``base`` (default: the proposed controller's, with the settings ``preset``
        :func:`needs`) with this mission's lead and altitude."""
        if base is None:
            base = ControllerConfig(**needs(preset).settings)
        return dataclasses.replace(base, lead=self.lead, altitude=self.altitude)

    def world(self, preset: str, seed: int, **overrides) -> World:
        """The preset's world for ``seed`` with this mission's UAV start and goal altitude (and
        any other :class:`~mjlos.core.world.WorldConfig` ``overrides``); the start area is kept
        clear of cylinders, so the worlds of missions with other offsets differ."""
        if overrides.keys() & {"altitude", "uav_ahead"}:
            raise InputError("Mission.world: the altitude and the UAV start are the mission's")
        return sample_world(
            preset, seed, altitude=self.altitude, uav_ahead=self.start_ahead, **overrides
        )


@dataclass(frozen=True)
class PresetNeeds:
    """What a preset needs beyond the defaults: controller ``settings``, an episode limit, its
    own default mission, and whether the soak leaves it out of its default presets (``own``)."""

    settings: dict = dataclasses.field(default_factory=dict)
    max_steps: int = 4000  # Section 3.3
    mission: str = "forward"
    own: bool = False


# The city's step visits the cylinders within 60 m of the vehicles (spec §7.11) and its 1.4 km
# mission takes about 5 200 steps; the canyon's problem is posed for a 30 m lead and takes no
# elevated occluders.
PRESET_NEEDS: dict[str, PresetNeeds] = {
    "city": PresetNeeds(settings={"local_range": 60.0}, max_steps=10_000, own=True),
    "canyon": PresetNeeds(mission="lead30", own=True),
}


def needs(preset: str | None) -> PresetNeeds:
    """The :class:`PresetNeeds` of ``preset`` (the defaults for any other, or None)."""
    return PRESET_NEEDS.get(preset, _DEFAULT_NEEDS)


_DEFAULT_NEEDS = PresetNeeds()


MISSIONS: dict[str, Mission] = {
    m.name: m
    for m in (
        Mission("forward", 10.0, 20.0, 5.0, "the default: 10 m ahead at 20 m (d_d = 22.4 m)"),
        Mission("lead15", 15.0, 20.0, 5.0, "15 m ahead at 20 m (d_d = 25 m)"),
        Mission.from_d_d("fig7", 5.0, 20.0, 5.0, "the paper's Fig. 7: 5 m offset, d_d = 20 m"),
        Mission.from_d_d("fig8", 15.0, 30.0, 15.0, "the paper's Fig. 8: 15 m offset, d_d = 30 m"),
        Mission("overhead", 0.0, 20.0, 5.0, "lead 0: the UAV over the rover, the degenerate case"),
        Mission("lead30", 30.0, 20.0, 5.0, "30 m ahead at 20 m: a U-turn ahead in the canyon"),
    )
}


def get_mission(name: str) -> Mission:
    if name not in MISSIONS:
        raise InputError(f"mission: expected one of {', '.join(MISSIONS)}, got {name!r}")
    return MISSIONS[name]
