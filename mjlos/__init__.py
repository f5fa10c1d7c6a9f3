"""mjlos: cooperative UAV–UGV navigation under a line-of-sight constraint (Wen et al., Drones 2026).

The numerical core (this package's modules except ``mjcf``, ``sim`` and ``vehicles``) is numpy
and numba and never imports MuJoCo.
"""

import hashlib
import os
from pathlib import Path

# Headless rendering by default (EGL, Mesa works without a GPU); dm_control reads this when it is
# first imported, so it is set before anything can import it. An explicit MUJOCO_GL wins.
os.environ.setdefault("MUJOCO_GL", "egl")


def _numba_cache_dir() -> None:
    """Keep numba's on-disk cache in a folder named by a hash of mjlos's own sources.

    Numba checks a cached function against its own file only, not against the functions it
    inlined from other files; keying the folder on every source file means an edit anywhere
    recompiles, never reuses stale machine code. ``NUMBA_CACHE_DIR`` set by the user wins.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    import numba

    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for d in (root, root.parent / "baselines"):
        for f in sorted(d.glob("*.py")) if d.is_dir() else ():
            h.update(f.name.encode() + f.read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    path = base / "mjlos" / f"numba-{h.hexdigest()[:16]}"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # numba falls back to __pycache__ beside the sources
    numba.config.CACHE_DIR = str(path)


_numba_cache_dir()

from mjlos.config import ControllerConfig  # noqa: E402
from mjlos.controller import Controller  # noqa: E402
from mjlos.errors import InputError  # noqa: E402
from mjlos.geometry import Cylinders  # noqa: E402
from mjlos.world import PRESETS, World, WorldConfig, sample_world  # noqa: E402

__all__ = [
    "PRESETS",
    "Controller",
    "ControllerConfig",
    "Cylinders",
    "InputError",
    "World",
    "WorldConfig",
    "sample_world",
]
__version__ = "0.2.0"
