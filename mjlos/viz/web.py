"""The Rerun web viewer: serve a recording, open it in a (headless) browser, take a picture.

``WebViewer(rrd)`` serves a ``.rrd`` file with Rerun's own CLI (``rerun --serve-web``: the
wasm viewer over HTTP, the recording over gRPC) on free local ports; ``viewer.url`` is the page
to open. :func:`screenshot` opens it in headless Chromium through Playwright (the Python package
alone, with the system's Chromium: no browser download), waits for the viewer, can pause it
at a given ``step`` of the timeline (through the viewer's own time field) and saves a PNG.
:func:`project` maps world points to the pixels of the 3D view of :func:`mjlos.viz.rerun_log.
blueprint`, for tests that check what was drawn where.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import socket
import subprocess
import time
import urllib.parse
from pathlib import Path

import numpy as np

from mjlos.errors import InputError

__all__ = [
    "BROWSER_ARGS",
    "WebViewer",
    "find_browser",
    "free_port",
    "page_url",
    "project",
    "rerun_binary",
    "screenshot",
]

# Chromium in a sandboxless container, WebGL through SwiftShader (no GPU), and none of the
# background connections a closed network refuses.
BROWSER_ARGS = (
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
)
LOAD_S = 20.0  # the wasm viewer needs about this long on 2 CPU cores with software WebGL
LOAD_MAX_S = 90.0  # ... and up to this long when the cores are busy: the page is polled until drawn
BLANK_SHARE = 0.9  # a page whose pixels are this share one colour is not drawn yet
VIEW_FOV_Y = 57.5  # degrees: the Rerun 3D view's vertical field of view, measured (rerun 0.46)


def rerun_binary() -> str:
    """The Rerun CLI executable itself (the ``rerun`` script on PATH is a Python wrapper that
    starts it as a child, which outlives a wrapper that is killed)."""
    try:
        import rerun_cli  # ships with rerun-sdk

        exe = Path(rerun_cli.__file__).with_name("rerun")
        if exe.is_file():
            return str(exe)
    except ImportError:
        pass
    exe = shutil.which("rerun")
    if exe is None:
        raise InputError("rerun: the Rerun CLI is not installed (pip install rerun-sdk)")
    return exe


def find_browser() -> str | None:
    """A Chromium executable: ``$MJLOS_CHROMIUM`` when set, else the first on ``PATH`` (Debian's
    ``chromium`` first), or None."""
    env = os.environ.get("MJLOS_CHROMIUM")
    if env:
        if not (os.path.isfile(env) and os.access(env, os.X_OK)):
            raise InputError(f"MJLOS_CHROMIUM: expected an executable file, got {env!r}")
        return env
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        exe = shutil.which(name)
        if exe:
            return exe
    return None


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def page_url(web_port: int, grpc_port: int) -> str:
    """The viewer page that opens the recording served on ``grpc_port`` (WebGL renderer)."""
    source = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc_port}/proxy", safe="")
    return f"http://127.0.0.1:{web_port}/?url={source}&renderer=webgl"


def _listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


class WebViewer:
    """Rerun's web viewer serving one recording, until :meth:`close` (a context manager)."""

    def __init__(self, rrd: str | os.PathLike, web_port: int | None = None,
                 grpc_port: int | None = None, timeout_s: float = 30.0):  # fmt: skip
        self.rrd = Path(rrd)
        if not self.rrd.is_file():
            raise InputError(f"{self.rrd}: not a recording file")
        self.web_port = web_port or free_port()
        self.grpc_port = grpc_port or free_port()
        cmd = [rerun_binary(), "--serve-web", "--web-viewer-port", str(self.web_port), "--port",
               str(self.grpc_port), str(self.rrd)]  # fmt: skip
        self._proc = subprocess.Popen(
            cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
        )
        deadline = time.monotonic() + timeout_s
        while not (_listening(self.web_port) and _listening(self.grpc_port)):
            if self._proc.poll() is not None:
                err = self._proc.stderr.read().decode(errors="replace").strip().splitlines()
                raise InputError(f"rerun --serve-web exited: {err[-1] if err else 'no message'}")
            if time.monotonic() > deadline:
                self.close()
                raise InputError(f"rerun --serve-web did not listen within {timeout_s:.0f} s")
            time.sleep(0.2)

    @property
    def url(self) -> str:
        return page_url(self.web_port, self.grpc_port)

    def close(self) -> None:
        if self._proc.poll() is None:
            os.killpg(self._proc.pid, signal.SIGTERM)
            try:
                self._proc.wait(5.0)
            except subprocess.TimeoutExpired:
                os.killpg(self._proc.pid, signal.SIGKILL)
                self._proc.wait()

    def __enter__(self) -> WebViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def screenshot(
    url: str, out: str | os.PathLike, *, width: int = 1600, height: int = 1000,
    load_s: float = LOAD_S, step: int | None = None, browser: str | None = None,
) -> Path:  # fmt: skip
    """Open ``url`` in headless Chromium, wait ``load_s`` for the viewer and save a PNG of the
    page. With ``step``, playback is paused and the time cursor set to that step first (the
    play button and the time field of the viewer's bottom bar)."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise InputError(
            'screenshot: needs the playwright package (pip install -e ".[web]")'
        ) from None
    exe = browser or find_browser()
    if exe is None:
        raise InputError("screenshot: no Chromium found (Debian: apt-get install chromium)")
    out = Path(out)
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=list(BROWSER_ARGS))
        try:
            page = b.new_page(viewport={"width": width, "height": height})
            page.goto(url)
            page.wait_for_timeout(1000 * load_s)
            _wait_drawn(page, max(0.0, LOAD_MAX_S - load_s))
            if step is not None:
                bar = height - 14  # the bottom bar: play/pause at its left, the time at its right
                page.mouse.click(26, bar)
                page.wait_for_timeout(1000)
                page.mouse.click(width - 51, bar)
                page.wait_for_timeout(500)
                page.keyboard.press("Control+A")
                page.wait_for_timeout(300)
                # one key at a time: a busy viewer dropped keys typed at once ("218" became "8")
                page.keyboard.type(str(int(step)), delay=150)
                page.wait_for_timeout(300)
                page.keyboard.press("Enter")
                page.wait_for_timeout(5000)
            page.screenshot(path=str(out))
        finally:
            b.close()
    return out


def _blank(png: bytes) -> bool:
    """Whether a screenshot is one colour over :data:`BLANK_SHARE` of its pixels."""
    import imageio.v3 as iio

    img = iio.imread(png)[..., :3].reshape(-1, 3)
    _, counts = np.unique(img[:: max(1, len(img) // 20000)], axis=0, return_counts=True)
    return counts.max() >= BLANK_SHARE * counts.sum()


def _wait_drawn(page, more_s: float) -> None:
    """Poll the page once a second for up to ``more_s`` s more until the viewer has drawn it
    (a loaded machine's software WebGL can take several times :data:`LOAD_S`)."""
    deadline = time.monotonic() + more_s
    while _blank(page.screenshot()) and time.monotonic() < deadline:
        page.wait_for_timeout(1000)


def project(points, eye, target, rect, fov_y: float = VIEW_FOV_Y, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Pixels ``(K, 2)`` of world points ``(K, 3)`` in a perspective view from ``eye`` looking
    at ``target`` (``up`` the world's up), drawn into ``rect = (x0, y0, w, h)`` with a vertical
    field of view ``fov_y`` [deg]."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    eye, target = np.asarray(eye, dtype=float), np.asarray(target, dtype=float)
    f = target - eye
    f /= np.linalg.norm(f)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    q = pts - eye
    z = q @ f
    x0, y0, w, h = rect
    k = 0.5 * h / math.tan(math.radians(fov_y) / 2)
    return np.column_stack([x0 + w / 2 + k * (q @ r) / z, y0 + h / 2 - k * (q @ u) / z])
