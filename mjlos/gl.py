"""The ``MUJOCO_GL`` rendering backend: a headless default, and bad values reported where they matter.

mujoco and dm_control read ``MUJOCO_GL`` once, when first imported, and both raise at import
for a value they do not know (``MUJOCO_GL=bogus``), although most of mjlos never renders.
:func:`configure` (run by ``import mjlos``, before either can be imported through it) sets
``egl`` when the variable is unset, and sets a value neither accepts aside: the libraries then
import with rendering off, and :func:`check_rendering` raises the one-line
:class:`~mjlos.errors.InputError` where rendering is asked for. A backend that is valid but not
installed (``osmesa`` without libOSMesa) fails only when a context is made.
"""

from __future__ import annotations

import os

from mjlos.errors import InputError

__all__ = ["BACKENDS", "check_rendering", "configure", "rejected"]

BACKENDS = ("egl", "osmesa", "glfw")
# Values both mujoco (case-insensitive) and dm_control (exact) accept, besides BACKENDS.
_ON = ("", "on", "enable", "enabled", "true", "1")
_OFF = ("off", "disable", "disabled", "false", "0")
_REJECTED = "MJLOS_REJECTED_MUJOCO_GL"  # the set-aside value, kept for child processes too


def configure() -> None:
    """Default ``MUJOCO_GL`` to ``egl``; set a value mujoco or dm_control would refuse aside."""
    value = os.environ.get("MUJOCO_GL")
    if value is None:
        os.environ["MUJOCO_GL"] = "egl"
        return
    norm = value.strip().lower()
    if norm in BACKENDS + _ON + _OFF:
        os.environ["MUJOCO_GL"] = norm  # dm_control compares exactly
        return
    os.environ[_REJECTED] = value
    os.environ["MUJOCO_GL"] = "disable"


def rejected() -> str | None:
    """The ``MUJOCO_GL`` value :func:`configure` set aside, or ``None``."""
    if os.environ.get("MUJOCO_GL") != "disable":
        return None
    return os.environ.get(_REJECTED)


def check_rendering() -> None:
    """:class:`InputError` if ``MUJOCO_GL`` names no backend (call before rendering)."""
    bad = rejected()
    if bad is not None:
        raise InputError(f"MUJOCO_GL: expected one of {', '.join(BACKENDS)} to render, got {bad!r}")
