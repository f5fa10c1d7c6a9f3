"""The Rerun web viewer, looked at in a real browser (issue 22): ``mjlos view --web RUN`` serves
a run, headless Chromium opens it through Playwright, and the picture is checked where the
geometry says things must be: the vehicles and the LOS segment at their projected pixels, the
occluder that appeared, and a drawn series in every plot panel.

Skips (with the reason) where Chromium or the playwright package is absent; ``.ci/run``
installs both (Debian's ``chromium``, the ``[test]`` extra).
"""

import importlib.util

import numpy as np
import pytest

from mjlos.core.missions import get_mission
from mjlos.core.scenarios import scenario
from mjlos.experiments.runfolder import load_run
from mjlos.experiments.study import RunOptions, run, save
from mjlos.viz.rerun_log import (
    BLOCKED,
    CLEAR,
    OCCLUDER_COLOR,
    SERIES,
    UAV_COLOR,
    UGV_COLOR,
    eye_pose,
)
from mjlos.viz.web import find_browser, project

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(find_browser() is None, reason="no Chromium (Debian package chromium)"),
    pytest.mark.skipif(
        importlib.util.find_spec("playwright") is None,
        reason="no playwright (pip install playwright)",
    ),
]

W, H = 1600, 1000
# The shipped blueprint's panels at this page size (rerun 0.46): the 3D scene takes 3/5 of the
# width below the top bar and its title, above the time bar; six plots share the other 2/5.
SCENE = (0, 50, 958, 915)
PLOTS_X, PLOTS_TOP, PLOTS_BOTTOM = (962, W), 38, 968


def _mask(img: np.ndarray, rgb, tol: int = 45) -> np.ndarray:
    return np.abs(img[..., :3].astype(int) - np.array(rgb[:3])).sum(-1) < tol


def _near(mask: np.ndarray, points: np.ndarray, radius: float) -> int:
    """How many pixels of ``mask`` lie within ``radius`` of any of ``points`` (K, 2)."""
    ys, xs = np.nonzero(mask)
    if not len(xs):
        return 0
    d = np.hypot(xs[:, None] - points[None, :, 0], ys[:, None] - points[None, :, 1])
    return int((d.min(axis=1) <= radius).sum())


@pytest.fixture(scope="module")
def picture(tmp_path_factory):
    """A Fig. 8 run with a sudden occluder (dense seed 0, rollout), shot in the web viewer at
    the first step with LOS again after the tower appeared."""
    tmp = tmp_path_factory.mktemp("web")
    m = get_mission("fig8")
    world, _ = scenario("sudden_occluder", "dense", 0, m)
    ep = run(world, RunOptions(fidelity="rollout", config=m.config(), max_steps=320))
    folder = save(ep, tmp / "run")
    r = load_run(folder)
    clear = r.arrays["los_exact"]
    appear = round(float(world.motions[0].appear) / ep.trajectory.dt)
    lost = appear + int(np.argmax(~clear[appear:]))
    at = lost + int(np.argmax(clear[lost:]))
    assert at > lost >= appear, "the occluder must cost the link, and the link come back"
    from mjlos.tools.cli import main

    out = tmp / "shot.png"
    assert main(["view", "--web", str(folder), "--at", str(at), "--screenshot", str(out)]) == 0
    import imageio.v3 as iio

    return iio.imread(out), r, at


def test_scene_shows_the_vehicles_and_the_link_where_they_are(picture):
    img, r, at = picture
    assert img.shape[:2] == (H, W)
    scene = np.zeros(img.shape[:2], dtype=bool)
    x0, y0, w, h = SCENE
    scene[y0 : y0 + h, x0 : x0 + w] = True
    x_u, x_v = r.arrays["x_u"][at], r.arrays["x_v"][at]
    eye, target = eye_pose(r.world, (x_u, x_v))
    pu, pv = project([x_u, x_v], eye, target, SCENE)
    assert _near(_mask(img, UAV_COLOR) & scene, pu[None], 30) >= 20, pu
    assert _near(_mask(img, UGV_COLOR) & scene, pv[None], 30) >= 20, pv
    link = project(x_u + np.linspace(0.15, 0.85, 30)[:, None] * (x_v - x_u), eye, target, SCENE)
    colour = CLEAR if r.arrays["los_exact"][at] else BLOCKED
    assert _near(_mask(img, colour) & scene, link, 8) >= 30
    tower = r.world.obstacles.centers[r.world.motions[0].index]
    axis = project(tower + np.linspace(0.0, 30.0, 10)[:, None] * [0, 0, 1], eye, target, SCENE)
    rgb = img[..., :3].astype(int)
    red = (rgb[..., 0] > 90) & (rgb[..., 0] > 2 * rgb[..., 1]) & (rgb[..., 0] > 2 * rgb[..., 2])
    assert OCCLUDER_COLOR[0] > 2 * max(OCCLUDER_COLOR[1:3])  # drawn red, shaded by the light
    assert _near(red & scene, axis, 40) >= 200


def test_every_plot_panel_draws_its_series(picture):
    img = picture[0]
    top, bottom = PLOTS_TOP, PLOTS_BOTTOM
    groups = []  # the blueprint's six panels, in order: their series colours
    for prefix in ("plots/los", "plots/eigenvalues", "plots/speed", "plots/clearance",
                   "plots/distance", "plots/raw"):  # fmt: skip
        groups.append([c for p, (_, _, cs) in SERIES.items() if p.startswith(prefix) for c in cs])
    span = (bottom - top) / len(groups)
    for i, colours in enumerate(groups):
        band = np.zeros(img.shape[:2], dtype=bool)
        band[int(top + i * span) : int(top + (i + 1) * span), PLOTS_X[0] : PLOTS_X[1]] = True
        drawn = [int((_mask(img, c, 40) & band).sum()) for c in colours]
        assert max(drawn) >= 40, (i, colours, drawn)
