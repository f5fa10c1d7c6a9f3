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
    "PRESET_MAX_STEPS",
    "PRESET_SETTINGS",
    "Mission",
    "get_mission",
    "max_steps_of",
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
        """``base`` (default: the proposed controller's, with the :data:`PRESET_SETTINGS` of
        ``preset``) with this mission's lead and altitude."""
        if base is None:
            base = ControllerConfig(**PRESET_SETTINGS.get(preset, {}))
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


# What a preset needs of the controller and the episode beyond the defaults: the city's step
# visits the cylinders within 60 m of the vehicles (spec §7.11), and its 1.4 km mission takes
# about 5 200 steps, more than Section 3.3's 4 000.
PRESET_SETTINGS: dict[str, dict] = {"city": {"local_range": 60.0}}
PRESET_MISSION = {"canyon": "lead30"}  # a preset's own mission, where it has one (mjlos bound)
PRESET_MAX_STEPS: dict[str, int] = {"city": 10_000}
# left out where many cheap episodes of every kind are wanted (the soak's default): the city is
# large, the canyon has its own mission and takes no elevated occluders
LARGE_PRESETS = ("city", "canyon")


def max_steps_of(preset: str | None) -> int:
    """The episode limit of ``preset``: Section 3.3's 4 000, or its :data:`PRESET_MAX_STEPS`."""
    return PRESET_MAX_STEPS.get(preset, 4000)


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
