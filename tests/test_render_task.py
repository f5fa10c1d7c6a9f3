"""The task drawn by MuJoCo itself (issue 20): ``physics.render`` shows the LOS segment in the
ray's verdict's colour at its projected pixels, on a clear frame and on a blocked one, and the
vehicles' markers; ``draw_task=False`` renders the bare model."""

import numpy as np
import pytest
from dm_control.mujoco import Camera

from mjlos.core.chain import relay_starts
from mjlos.core.missions import MISSIONS
from mjlos.core.scenarios import scenario
from mjlos.sim.physics import ChainPhysics, LOSPhysics

H, W = 240, 320


def _pixels(physics, points, camera_id):
    """The pixels ``(col, row)`` of world points for the camera (dm_control's camera matrix)."""
    m = Camera(physics, H, W, camera_id).matrix
    x = m @ np.c_[points, np.ones(len(points))].T
    px = (x[:2] / x[2]).T
    ahead = x[2] < 0  # (dm_control's matrix: negative for points in front of the camera)
    inside = (px[:, 0] >= 1) & (px[:, 0] < W - 1) & (px[:, 1] >= 1) & (px[:, 1] < H - 1)
    seen = px[ahead & inside]
    assert len(seen) >= 4, "the segment is out of the camera's view"
    return seen


def _share(image, pixels, want):
    """The share of ``pixels`` with a pixel of colour class ``want`` within 1 px."""
    hits = 0
    for c, r in np.round(pixels).astype(int):
        patch = image[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2].reshape(-1, 3).astype(int)
        red, green, blue = patch[:, 0], patch[:, 1], patch[:, 2]
        if want == "green":
            hits += bool(np.any((green > 150) & (red < 120) & (blue < 120)))
        else:
            hits += bool(np.any((red > 150) & (green < 90) & (blue < 90)))
    return hits / len(pixels)


def _segment(a, b, n=48):
    s = np.linspace(0.02, 0.98, n)[:, None]
    return a + s * (b - a)


@pytest.mark.parametrize("kind, clear", [("plain", True), ("nlos_start", False)])
def test_the_los_segment_is_drawn_in_its_verdicts_colour(kind, clear):
    world, _ = scenario(kind, "dense", 0, MISSIONS["forward"])
    ph = LOSPhysics.from_world(world, "kinematic")
    ph.reset_to_start()
    assert ph.los_ray() is clear
    cam = "chase"  # behind the rover, the segment up to the UAV
    drawn = ph.render(H, W, camera_id=cam)
    bare = ph.render(H, W, camera_id=cam, draw_task=False)
    px = _pixels(ph, _segment(ph.uav_position(), ph.rover_position()), cam)
    want = "green" if clear else "red"
    assert _share(drawn, px, want) >= 0.5
    assert _share(bare, px, want) <= 0.1  # the colour is the drawing's, not the scene's
    other = "red" if clear else "green"
    assert _share(drawn, px, other) <= 0.1
    # a user's own callback still runs, after the task's geoms
    seen = []
    ph.render(H, W, camera_id=cam, scene_callback=lambda p, s: seen.append(s.ngeom))
    assert seen and seen[0] > 0


def test_a_chain_draws_every_link():
    """Two links (rover → relay → scout) in a dense world, each green at its pixels (the free
    camera sees both whole), a relay's marker beside the scout's."""
    world = MISSIONS["forward"].world("dense", 0)
    ph = ChainPhysics.from_chain(world, relay_starts(world, 1, 15.0), "kinematic")  # 16 m apart
    ph.reset_to_start()
    assert ph.link_rays().all()
    nodes = np.vstack([ph.rover_position(), ph.uav_positions()])
    image = ph.render(H, W, camera_id=-1)
    bare = ph.render(H, W, camera_id=-1, draw_task=False)
    for j in range(2):
        px = _pixels(ph, _segment(nodes[j + 1], nodes[j]), -1)
        assert _share(image, px, "green") >= 0.3 and _share(bare, px, "green") <= 0.1, (
            j
        )  # (a part under the markers)
