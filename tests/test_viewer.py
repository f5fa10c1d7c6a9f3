"""``mjlos view`` really run: Xvfb, the dm_control viewer window, key presses, two screenshots.

Needs the Debian packages ``xvfb`` (Xvfb), ``x11-apps`` (xwd) and ``xdotool``; skipped without.
"""

from __future__ import annotations

import os
import select
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow

DEBIAN_PACKAGE = {"Xvfb": "xvfb", "xwd": "x11-apps", "xdotool": "xdotool"}
SCREEN = (1280, 720)
WINDOW_TIMEOUT_S = 120.0  # imports, world, MJCF, a cold numba compile (~10 s idle, more loaded)
# ``]`` cycles free -> overview -> uav_view -> chase (the model's camera order); the chase
# camera tracks the rover, so the whole picture changes while the rover drives.
PRESSES_TO_CHASE = 3
# The status panel, bottom left (7 lines, 193 x 166 px at this size): its clock always changes.
STATUS_PANEL = (slice(SCREEN[1] - 180, None), slice(0, 260))
FRAME_TIMEOUT_S = 20.0
MIN_STD = 20.0  # a rendered arena: ~38; a black or flat screen: ~0
MIN_CHANGED = 0.01  # fraction of pixels; the chase camera while driving: ~0.45, paused: 0


def read_xwd(path: Path) -> np.ndarray:
    """An XWD screen dump (ZPixmap, TrueColor) -> (H, W, 3) uint8 RGB."""
    data = path.read_bytes()
    h = np.frombuffer(data, ">u4", count=25)
    header_size, fmt, width, height = int(h[0]), int(h[2]), int(h[4]), int(h[5])
    byte_order, bits_per_pixel, bytes_per_line, ncolors = (
        int(h[7]),
        int(h[11]),
        int(h[12]),
        int(h[19]),
    )
    assert fmt == 2 and bits_per_pixel in (24, 32), (
        f"unsupported XWD: format {fmt}, {bits_per_pixel} bpp"
    )
    nbytes = bits_per_pixel // 8
    rows = np.frombuffer(
        data, np.uint8, count=bytes_per_line * height, offset=header_size + 12 * ncolors
    ).reshape(height, bytes_per_line)
    px = rows[:, : width * nbytes].reshape(height, width, nbytes).astype(np.uint32)
    if byte_order == 0:  # LSBFirst: least significant byte first
        px = px[..., ::-1]
    value = np.zeros((height, width), np.uint32)
    for i in range(nbytes):
        value = (value << 8) | px[..., i]
    channels = []
    for mask in (int(m) for m in h[14:17]):  # red, green, blue masks
        shift = (mask & -mask).bit_length() - 1
        channels.append(((value & mask) >> shift).astype(np.uint8))
    return np.stack(channels, axis=-1)


def _view(image: np.ndarray) -> np.ndarray:
    """The 3-D view: the image with the status panel (whose clock always changes) blacked out."""
    view = image.copy()
    view[STATUS_PANEL] = 0
    return view


def _changed(a: np.ndarray, b: np.ndarray) -> float:
    """The fraction of pixels of the 3-D view that differ visibly between two screenshots."""
    diff = np.abs(_view(a).astype(np.int16) - _view(b).astype(np.int16)).max(axis=-1)
    return float(np.mean(diff > 24))


def _x(display: str, *args: str, timeout: float = 10.0) -> subprocess.CompletedProcess:
    env = {**os.environ, "DISPLAY": display}
    return subprocess.run(args, env=env, capture_output=True, timeout=timeout, check=False)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


@pytest.fixture
def display():
    """A fresh Xvfb server; ``-displayfd`` lets it pick a free display number and say when ready."""
    missing = [
        f"{exe} (Debian package {pkg})"
        for exe, pkg in DEBIAN_PACKAGE.items()
        if not shutil.which(exe)
    ]
    if missing:
        pytest.skip(f"not installed: {', '.join(missing)}")
    xvfb = subprocess.Popen(
        [
            "Xvfb",
            "-displayfd",
            "1",
            "-screen",
            "0",
            f"{SCREEN[0]}x{SCREEN[1]}x24",
            "-nolisten",
            "tcp",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
    )
    try:
        ready, _, _ = select.select([xvfb.stdout], [], [], 10.0)
        number = xvfb.stdout.readline().strip() if ready else b""
        if not number.isdigit():
            pytest.fail(f"Xvfb did not report a display within 10 s (exit code {xvfb.poll()})")
        yield f":{number.decode()}"
    finally:
        _stop(xvfb)


def test_viewer_shows_the_scene_and_it_moves(display, tmp_path):
    err_path = tmp_path / "viewer.stderr"
    env = {**os.environ, "DISPLAY": display, "MUJOCO_GL": "glfw"}
    env.pop("WAYLAND_DISPLAY", None)
    with err_path.open("wb") as err:
        viewer = subprocess.Popen(
            [sys.executable, "-m", "mjlos.tools.cli", "view"],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
    try:

        def alive() -> None:
            if viewer.poll() is not None:
                pytest.fail(f"viewer exited with {viewer.returncode}:\n{err_path.read_text()}")

        deadline = time.monotonic() + WINDOW_TIMEOUT_S
        window = ""
        while not window:
            alive()
            assert time.monotonic() < deadline, (
                f"no viewer window after {WINDOW_TIMEOUT_S} s:\n{err_path.read_text()}"
            )
            time.sleep(0.25)
            found = _x(display, "xdotool", "search", "--onlyvisible", "--name", "^mjlos: ")
            window = found.stdout.decode().split("\n")[0]

        def shot(name: str, ok=None, timeout: float = 0.0) -> np.ndarray:
            """A screenshot, retaken every 0.5 s until ``ok(image)`` or ``timeout`` s."""
            deadline = time.monotonic() + timeout
            path = tmp_path / f"{name}.xwd"
            while True:
                alive()
                r = _x(display, "xwd", "-root", "-silent", "-out", str(path))
                assert r.returncode == 0, r.stderr.decode()
                image = read_xwd(path)
                if ok is None or ok(image) or time.monotonic() > deadline:
                    return image
                time.sleep(0.5)

        def press(*keys: str) -> None:
            r = _x(display, "xdotool", "windowfocus", window, "key", "--delay", "150", *keys)
            assert r.returncode == 0, r.stderr.decode()

        # Waits are polls, bounded: a loaded 2-core runner draws a frame in seconds, not 0.2 s.
        press("space")  # the viewer starts paused
        shot("first", lambda im: _view(im).std() > MIN_STD, FRAME_TIMEOUT_S)
        time.sleep(1.0)  # past a first frame grabbed half drawn
        scene = shot("free")
        press(*["bracketright"] * PRESSES_TO_CHASE)
        switched = shot("switch", lambda im: _changed(scene, im) > MIN_CHANGED, FRAME_TIMEOUT_S)
        time.sleep(1.0)  # past a frame grabbed half free camera, half chase
        a = shot("chase0")
        time.sleep(2.0)
        b = shot("chase1", lambda im: _changed(a, im) > MIN_CHANGED, FRAME_TIMEOUT_S)
        alive()
    finally:
        _stop(viewer)

    stderr = err_path.read_text()
    assert "intercepted an environment error" not in stderr, stderr
    assert scene.shape == (SCREEN[1], SCREEN[0], 3)
    view = _view(scene)
    assert view.std() > MIN_STD, f"blank screen (pixel std {view.std():.1f})"
    colours = len(np.unique(view.reshape(-1, 3), axis=0))
    assert colours > 100, f"only {colours} distinct colours"
    assert _changed(scene, switched) > MIN_CHANGED, (
        "the chase camera did not replace the free camera"
    )
    assert _changed(a, b) > MIN_CHANGED, (
        f"only {_changed(a, b):.2%} of the pixels changed in 2 s of the chase camera: nothing moves"
    )
    # the LOS segment (drawn by the viewer's scene callback) shows in the chase view: green
    green = _green(_view(b))
    assert green.sum() > 30, f"no LOS segment in the chase view ({green.sum()} green pixels)"


_HUMAN_SCRIPT = """
import sys, numpy as np
import mjlos.tasks.gym as mg
env = mg.make("level0_kinematic", seed=0, render_mode="human")
env.reset(seed=0)
for _ in range(30):
    env.step(np.array([1.0, 0.0, 0.0, 1.0, 0.0]))
print("stepped", env.unwrapped._window.is_running(), flush=True)
sys.stdin.readline()  # hold the window open until the test has its screenshot
env.close()
print("closed", flush=True)
"""


def test_gymnasium_human_mode_shows_the_scene_with_the_link(display, tmp_path):
    """``render_mode="human"``: MuJoCo's passive viewer opens, follows the steps, draws the LOS
    segment in its colour (clear: green), and closes with the environment."""
    env = {**os.environ, "DISPLAY": display}
    env.pop("WAYLAND_DISPLAY", None)
    proc = subprocess.Popen([sys.executable, "-c", _HUMAN_SCRIPT], env=env, text=True,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    try:
        ready, _, _ = select.select([proc.stdout], [], [], WINDOW_TIMEOUT_S)
        line = proc.stdout.readline() if ready else ""
        assert line.strip() == "stepped True", (
            f"{line!r}\n{proc.stderr.read() if proc.poll() else ''}"
        )
        path = tmp_path / "human.xwd"
        image = np.zeros((1, 1, 3), np.uint8)
        deadline = time.monotonic() + FRAME_TIMEOUT_S
        # the viewer draws on its own thread: a loaded machine shows a first frame without
        # the user geoms, so poll until the link is there (or the time is up)
        while (
            not (image.std() > MIN_STD and _green(image).sum() > 30) and time.monotonic() < deadline
        ):
            time.sleep(0.5)
            r = _x(display, "xwd", "-root", "-silent", "-out", str(path))
            assert r.returncode == 0, r.stderr.decode()
            image = read_xwd(path)
        proc.stdin.write("\n")
        proc.stdin.flush()
        assert proc.stdout.readline().strip() == "closed"
        assert proc.wait(timeout=20) == 0
    finally:
        _stop(proc)
    assert image.std() > MIN_STD, f"blank window (pixel std {image.std():.1f})"
    green = _green(image)
    assert green.sum() > 30, f"no LOS segment in the window ({green.sum()} green pixels)"


def _green(image: np.ndarray) -> np.ndarray:
    """The pixels of the clear link's green (overlay.CLEAR_RGBA as the screen shows it)."""
    px = image.astype(int)
    return (px[..., 1] > 170) & (px[..., 0] < 110) & (px[..., 2] < 130)
