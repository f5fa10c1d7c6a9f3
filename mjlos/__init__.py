"""mjlos: cooperative UAV–UGV navigation under a line-of-sight constraint (Wen et al., Drones 2026).

The numerical core (this package's modules except ``mjcf``, ``sim`` and ``vehicles``) is numpy
and numba and never imports MuJoCo. ``import mjlos`` itself is cheap: the names below are loaded
on first use, so a command line that imports its tool first (and numba, MuJoCo later) can answer
Ctrl-C or a bad option in one line.
"""

from __future__ import annotations

import importlib

from mjlos.sim import gl

# Headless rendering by default (EGL); a MUJOCO_GL value that mujoco or dm_control would refuse
# at import is set aside, so that only rendering fails, in one line (mjlos.sim.gl).
gl.configure()

_EXPORTS = {
    "ControllerConfig": "mjlos.core.config",
    "Controller": "mjlos.core.controller",
    "InputError": "mjlos.errors",
    "Cylinders": "mjlos.core.geometry",
    "PRESETS": "mjlos.core.world",
    "World": "mjlos.core.world",
    "WorldConfig": "mjlos.core.world",
    "sample_world": "mjlos.core.world",
}
__all__ = sorted(_EXPORTS)
__version__ = "0.2.0"


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'mjlos' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
