"""mjlos: cooperative UAV–UGV navigation under a line-of-sight constraint (Wen et al., Drones 2026).

The numerical core (this package's top-level modules except ``mjcf`` and ``sim``) is pure numpy
and never imports MuJoCo.
"""

import os

# Headless rendering by default (EGL, Mesa works without a GPU); dm_control reads this when it is
# first imported, so it is set before anything can import it. An explicit MUJOCO_GL wins.
os.environ.setdefault("MUJOCO_GL", "egl")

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
