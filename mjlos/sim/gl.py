"""The ``MUJOCO_GL`` rendering backend: a headless default, and bad values reported where they matter.

mujoco and dm_control read ``MUJOCO_GL`` once, when first imported, and both raise at import
for a value they do not know (``MUJOCO_GL=bogus``), although most of mjlos never renders.
:func:`configure` (run by ``import mjlos``, before either can be imported through it) sets
``egl`` when the variable is unset, and sets a value neither accepts aside: the libraries then
import with rendering off, and :func:`check_rendering` raises the one-line
:class:`~mjlos.errors.InputError` where rendering is asked for. A backend that is valid but not
installed (``osmesa`` without libOSMesa) fails only when a context is made:
:func:`context_errors` turns that failure into one :class:`GLBackendError` naming
``MUJOCO_GL``, what to install, and another backend that works here (probed in a fresh process).
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import traceback
from collections.abc import Iterator

from mjlos.errors import InputError

__all__ = [
    "BACKENDS",
    "GLBackendError",
    "check_rendering",
    "configure",
    "context_error",
    "context_errors",
    "dm_control_backend",
    "probe",
    "rejected",
]

BACKENDS = ("egl", "osmesa", "glfw")
INSTALL = {
    "egl": "install Mesa's EGL (Debian: libegl1 libgl1-mesa-dri)",
    "osmesa": "install OSMesa (Debian: libosmesa6)",
    "glfw": "run under a display (xvfb-run) with GLFW installed",
}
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


class GLBackendError(InputError):
    """The ``MUJOCO_GL`` backend could not make an OpenGL context; the message names the fix (an
    :class:`~mjlos.errors.InputError`: the command line reports it in one line)."""


def dm_control_backend() -> str:
    """The backend dm_control chose at its import (it reads ``MUJOCO_GL`` only then)."""
    from dm_control import _render

    return str(_render.BACKEND or "(none)")


def probe(backend: str) -> str | None:
    """``None`` if ``backend`` makes a dm_control rendering context in a fresh process, else its
    error (one line)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYOPENGL_PLATFORM", _REJECTED)}
    env["MUJOCO_GL"] = backend
    code = (
        "from dm_control.mujoco import Physics; Physics.from_xml_string('<mujoco/>').render(16, 16)"
    )
    try:
        r = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
        )
    except (OSError, subprocess.TimeoutExpired) as e:
        return str(e)
    if r.returncode == 0:
        return None
    lines = [ln.strip() for ln in r.stderr.splitlines() if ln.strip() and ln.strip()[0] != "^"]
    errors = [ln for ln in lines if ln.split(":")[0].endswith(("Error", "Exception"))]
    return _short((errors or lines or [f"exit status {r.returncode}"])[0])


def _short(text: str, limit: int = 160) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def context_error(error: BaseException) -> GLBackendError:
    """The one-line error for a failed rendering context: the backend, its error, the fix."""
    used = dm_control_backend()
    first = _short(
        f"{type(error).__name__}: {error}" if str(error).strip() else type(error).__name__
    )
    wanted = os.environ.get("MUJOCO_GL", "")
    if wanted in BACKENDS and wanted != used:
        return GLBackendError(
            f"rendering: dm_control was imported with MUJOCO_GL={used}, which cannot make an "
            f"OpenGL context ({first}); set MUJOCO_GL={wanted} in the environment before Python "
            "starts, or import mjlos before dm_control"
        )
    fix = INSTALL.get(used, f"set MUJOCO_GL to one of {', '.join(BACKENDS)}")
    head = f"rendering: MUJOCO_GL={used} cannot make an OpenGL context ({first}); {fix}"
    tried = []
    for b in BACKENDS:
        if b == used:
            continue
        err = probe(b)
        if err is None:
            return GLBackendError(f"{head}, or set MUJOCO_GL={b}, which works here")
        tried.append(f"MUJOCO_GL={b}: {err}")
    return GLBackendError(f"{head} (no other backend works here either: {'; '.join(tried)})")


@contextlib.contextmanager
def context_errors() -> Iterator[None]:
    """Around the making of a dm_control rendering context: a failure becomes
    :func:`context_error`, and the half-made context is retired so that neither its finaliser
    nor its exit hook prints a second traceback. A ``MUJOCO_GL`` set aside by
    :func:`configure` is reported first (:func:`check_rendering`)."""
    check_rendering()
    try:
        yield
    except Exception as e:  # the GL stacks raise anything from ImportError to their own errors
        _retire_half_made(e)
        raise context_error(e) from None


def _retire_half_made(error: BaseException) -> None:
    from dm_control._render.base import ContextBase

    for frame, _ in traceback.walk_tb(error.__traceback__):
        ctx = frame.f_locals.get("self")
        if isinstance(ctx, ContextBase) and not hasattr(ctx, "_patients"):
            with contextlib.suppress(Exception):
                ctx._render_executor.terminate()  # no cleanup: there is no context to free
