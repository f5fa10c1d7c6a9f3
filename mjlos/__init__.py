"""mjlos: cooperative UAV–UGV navigation under a line-of-sight constraint (Wen et al., Drones 2026).

The numerical core (this package's top-level modules except ``mjcf`` and ``sim``) is pure numpy
and never imports MuJoCo.
"""

from mjlos.config import ControllerConfig
from mjlos.controller import Controller
from mjlos.geometry import Cylinders
from mjlos.world import PRESETS, World, WorldConfig, sample_world

__all__ = [
    "PRESETS",
    "Controller",
    "ControllerConfig",
    "Cylinders",
    "World",
    "WorldConfig",
    "sample_world",
]
__version__ = "0.1.0"
