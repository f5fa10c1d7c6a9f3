"""The viewpoint search on its own (spec §7.5): :func:`mjlos.core.viewpoint.choose_viewpoint`
on hand-built cylinders, checked against the geometry of the links computed here by sampling.

The rover stands at the origin heading along +x and its predicted path stays there (no
prediction penalty); the UAV hovers over it at the cruise altitude.
"""

import dataclasses
import math

import numpy as np
import pytest

from mjlos.core.config import ControllerConfig
from mjlos.core.geometry import Cylinders
from mjlos.core.los import controller_table
from mjlos.core.params import pack_params
from mjlos.core.viewpoint import Viewpoint, choose_viewpoint, spot

X_V = (0.0, 0.0, 0.0)
T_HAT = (1.0, 0.0, 0.0)
CFG = ControllerConfig()
X_U = (0.0, 0.0, CFG.altitude)


def _search(cyl: Cylinders, cfg: ControllerConfig = CFG, current=(0, 0, 0), keep=False):
    """The search's choice for the scene, with ``current`` kept when ``keep``."""
    p = pack_params(cfg)[0]
    near, _ = controller_table(cyl)
    path = np.zeros((cfg.predict_steps, 3))  # the rover stays where it is
    vp = choose_viewpoint(X_U, X_V, path, T_HAT, cfg.lead, False, current, keep, p, near,
                          cfg.los_margin)  # fmt: skip
    assert isinstance(vp, Viewpoint)
    return vp


def _link_clearance(a, b, cyl: Cylinders, pad: float) -> float:
    """Least horizontal clearance of the link ``[a, b]`` from the cylinders, over the samples of
    it within each cylinder's slab grown by ``pad`` (10^5 samples: within 1e-3 m here)."""
    s = np.linspace(0.0, 1.0, 100_001)[:, None]
    pts = (1.0 - s) * np.asarray(a) + s * np.asarray(b)
    best = math.inf
    for c, r, h in zip(cyl.centers, cyl.radii, cyl.heights):
        inside = (pts[:, 2] >= c[2] - pad) & (pts[:, 2] <= c[2] + h + pad)
        if inside.any():
            best = min(best, np.hypot(*(pts[inside, :2] - c[:2]).T).min() - r)
    return best


def _spot(a: float, b: float, z: float) -> tuple:
    return spot(X_V, T_HAT, a, b, z)


def test_a_blocked_spot_ahead_gives_way_to_the_nearest_clear_lateral_one():
    """A 15 m cylinder halfway to the spot ahead blocks its link; the search keeps the full lead
    and moves sideways by the least lateral step whose link clears it by the margin."""
    cyl = Cylinders([[5.0, 0.0, 0.0]], [1.0], [15.0])
    margin = CFG.los_margin
    ahead = _spot(CFG.lead, 0.0, CFG.altitude)
    assert _link_clearance(ahead, X_V, cyl, margin) < 0.0  # the link passes through it
    offsets = [k * CFG.lateral_step for k in range(1, CFG.search_lateral + 1)]
    clear = [b for b in offsets if _link_clearance(_spot(CFG.lead, b, CFG.altitude), X_V, cyl,
                                                   margin) >= margin]  # fmt: skip
    assert clear and clear[0] > CFG.lateral_step  # the first lateral step is blocked too

    vp = _search(cyl)
    assert vp.feasible and vp.a == CFG.lead and vp.z == CFG.altitude
    assert abs(vp.b) == clear[0]
    assert vp.index == (0, round(vp.b / CFG.lateral_step), 0)
    chosen = _spot(vp.a, vp.b, vp.z)
    seen = _link_clearance(chosen, X_V, cyl, margin)
    assert seen >= margin
    # the link's closest approach, in closed form: the axis's distance from the line, less r
    assert vp.clearance == pytest.approx(5.0 * abs(vp.b) / math.hypot(vp.a, vp.b) - 1.0, abs=1e-12)
    assert vp.clearance == pytest.approx(seen, abs=1e-3)
    assert vp.tried >= 1

    free = _search(Cylinders.empty())  # without the cylinder: straight ahead
    assert (free.a, free.b, free.z, free.index) == (CFG.lead, 0.0, CFG.altitude, (0, 0, 0))


def _score(vp_index, cfg: ControllerConfig) -> float:
    """The score of candidate ``(ia, ib, 0)`` before the hysteresis bonus in a free world:
    ``w_lead a − w_lateral |b| − w_move ‖spot − x_u‖`` (no penalty applies)."""
    ia, ib, _ = vp_index
    a = cfg.lead * (1.0 - ia / (cfg.search_leads - 1))
    b = ib * cfg.lateral_step
    d = math.dist(_spot(a, b, cfg.altitude), X_U)
    return cfg.w_lead * a - cfg.w_lateral * abs(b) - cfg.w_move * d


@pytest.mark.parametrize("w_keep", [CFG.w_keep, 2.0])
def test_hysteresis_keeps_a_choice_unless_another_is_better_by_more_than_the_bonus(w_keep):
    """The current choice gets ``w_keep``: kept while the best candidate beats it by less,
    dropped for the best once it beats it by more."""
    cfg = dataclasses.replace(CFG, w_keep=w_keep)
    best = (0, 0, 0)
    free = Cylinders.empty()
    assert _search(free, cfg).index == best
    near_best = [(0, ib, 0) for ib in range(1, cfg.search_lateral + 1)]
    near_best += [(ia, 0, 0) for ia in range(1, cfg.search_leads)]
    slightly = [c for c in near_best if 0.0 < _score(best, cfg) - _score(c, cfg) < w_keep]
    clearly = [c for c in near_best if _score(best, cfg) - _score(c, cfg) > w_keep]
    assert slightly and clearly
    for current in slightly:
        assert _search(free, cfg, current, keep=True).index == current
        assert _search(free, cfg, current, keep=False).index == best  # no bonus: no hysteresis
    for current in clearly:
        assert _search(free, cfg, current, keep=True).index == best


def test_the_search_climbs_when_every_spot_at_the_cruise_altitude_is_blocked():
    """A 12 m cylinder between the rover and the spots ahead (lead only, three lateral offsets)
    blocks every link from the cruise altitude; ``search_climb`` adds spots that much higher,
    whose links pass over it: the search climbs. Without the climb it has no feasible spot."""
    cyl = Cylinders([[7.0, 0.0, 0.0]], [1.0], [12.0])
    cfg = dataclasses.replace(CFG, search_leads=1, search_lateral=1, search_climb=10.0)
    margin = cfg.los_margin
    offsets = [k * cfg.lateral_step for k in (-1, 0, 1)]
    for b in offsets:
        low = _spot(cfg.lead, b, cfg.altitude)
        high = _spot(cfg.lead, b, cfg.altitude + cfg.search_climb)
        assert _link_clearance(low, X_V, cyl, margin) < margin
        assert _link_clearance(high, X_V, cyl, margin) >= margin

    vp = _search(cyl, cfg)
    assert vp.feasible and vp.z == cfg.altitude + cfg.search_climb and vp.index[2] == 1
    assert (vp.a, vp.b) == (cfg.lead, 0.0)  # the least lateral offset of the climbed spots
    assert _link_clearance(_spot(vp.a, vp.b, vp.z), X_V, cyl, margin) >= margin

    flat = _search(cyl, dataclasses.replace(cfg, search_climb=0.0))
    assert not flat.feasible and flat.z == cfg.altitude
