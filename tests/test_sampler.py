"""The bucketed sampler (spec §7.10, 7.11) decides exactly as the check against every cylinder."""

import hashlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mjlos.core.world as W
from mjlos.core.world import PRESETS, WorldConfig, sample_world


def _free_brute(c, r, keep, cfg, xy, rad):
    """The check the sampler replaced: every candidate against every start, goal and cylinder."""
    d2 = (c[:, 0, None] - keep[None, :, 0]) ** 2 + (c[:, 1, None] - keep[None, :, 1]) ** 2
    ok = np.min(d2, axis=1) >= (r + cfg.keep_out) ** 2
    if len(rad):
        need = np.maximum(rad + (r + cfg.min_gap), 0.0) ** 2
        d2 = (c[:, 0, None] - xy[None, :, 0]) ** 2 + (c[:, 1, None] - xy[None, :, 1]) ** 2
        ok &= np.all(d2 >= need[None], axis=1)
    return ok


def _fallback_brute(r, keep, cfg, xy, rad):
    """The fallback grid as a dense boolean array: its free nodes in row-major order."""
    g = np.arange(0.0, cfg.field_size + 1e-9, W._GRID)
    free = np.ones((len(g), len(g)), dtype=bool)
    discs = [(k, r + cfg.keep_out) for k in keep]
    discs += [(c, max(rj + r + cfg.min_gap, 0.0)) for c, rj in zip(xy, rad)]
    for c, need in discs:
        x0, x1 = np.searchsorted(g, [c[0] - need, c[0] + need])
        y0, y1 = np.searchsorted(g, [c[1] - need, c[1] + need])
        dx2, dy2 = (g[x0:x1] - c[0]) ** 2, (g[y0:y1] - c[1]) ** 2
        free[y0:y1, x0:x1] &= dy2[:, None] + dx2[None, :] >= need * need
    iy, ix = np.nonzero(free)
    return ix, iy


def _scene(seed, n, on_nodes):
    rng = np.random.default_rng(seed)
    side = float(rng.choice([20.0, 37.3, 60.0]))
    cfg = WorldConfig(field_size=side, goal_v=(side, side), r_max=6.0,
                      min_gap=float(rng.choice([-1.0, 0.0, 0.25, 3.0])),
                      keep_out=float(rng.choice([0.0, 2.5, 8.0])))  # fmt: skip
    xy = rng.random((n, 2)) * side
    rad = rng.uniform(0.5, 6.0, n)
    if on_nodes:  # centres and radii on the grid's nodes: ties with the distances needed
        xy, rad = np.round(xy * 4) / 4, np.round(rad * 4) / 4
    return rng, cfg, xy, rad, rng.random((4, 2)) * side, float(rng.uniform(0.5, 4.0))


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 60), on_nodes=st.booleans())
def test_first_free_candidate_is_the_brute_forces(seed, n, on_nodes):
    rng, cfg, xy, rad, keep, r = _scene(seed, n, on_nodes)
    cell, nx = W._cells(cfg)
    head, nxt = np.full(nx * nx, -1), np.full(n, -1)  # each cell's cylinders, as _place_all links
    for k, (x, y) in enumerate(xy):
        b = W._bucket(x, y, cell, nx)
        nxt[k], head[b] = head[b], k
    c = rng.random((64, 2)) * cfg.field_size
    ok = np.flatnonzero(_free_brute(c, r, keep, cfg, xy, rad))
    first = W._first_free(c, r, keep, (r + cfg.keep_out) ** 2, r + cfg.min_gap, xy, rad, head,
                          nxt, cell, nx, -1.0)  # fmt: skip
    assert first == (ok[0] if len(ok) else -1)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 40), on_nodes=st.booleans())
def test_fallback_counts_and_picks_the_brute_forces_free_nodes(seed, n, on_nodes):
    _, cfg, xy, rad, keep, r = _scene(seed, n, on_nodes)
    ix, iy = _fallback_brute(r, keep, cfg, xy, rad)
    g = np.arange(0.0, cfg.field_size + 1e-9, W._GRID)
    centre = np.concatenate([keep, xy])
    need = np.concatenate([np.full(4, r + cfg.keep_out), np.maximum(rad + r + cfg.min_gap, 0.0)])
    free, span = W._free_rows(g, centre, need)
    assert free.sum() == len(ix)
    assert np.array_equal(free, np.bincount(iy, minlength=len(g)))  # row by row
    for pick in {0, len(ix) // 3, len(ix) - 1} if len(ix) else ():
        assert W._free_node(g, centre, need, free, span, pick) == (ix[pick], iy[pick])


@settings(max_examples=200, deadline=None)
@given(v=st.floats(-10.0, 80.0) | st.integers(-40, 400).map(lambda k: k * W._GRID),
       side=st.sampled_from([20.0, 37.3, 60.0]))  # fmt: skip
def test_nodes_below_is_numpys_searchsorted(v, side):
    """The fallback's spans count the grid's nodes below a value by arithmetic, then check."""
    g = np.arange(0.0, side + 1e-9, W._GRID)
    assert W._nodes_below(g, v, 1.0 / W._GRID) == np.searchsorted(g, v)


# dense seeds whose sampling takes the fallback (1, 4 and 11 times), with the sha256 (first 16
# hex digits) of their centres, radii, heights and attempt as the O(N²) sampler of 29905e4 drew them
FALLBACK_WORLDS = {82: "a32d9e4c874f6c75", 116: "d53ed4d0c8800a39", 124: "d450431126ff6129"}


def test_worlds_that_take_the_fallback_are_drawn_as_before(monkeypatch):
    calls = []
    real = W._centres
    monkeypatch.setattr(W, "_centres", lambda *a: calls.append(real(*a)) or calls[-1])
    for seed, digest in FALLBACK_WORLDS.items():
        w = sample_world("dense", seed)
        o = w.obstacles
        flat = np.concatenate([o.centers.ravel(), o.radii, o.heights, [w.meta["attempt"]]])
        assert hashlib.sha256(flat.tobytes()).hexdigest()[:16] == digest, seed
    assert sum(fallbacks for _, fallbacks in calls) == 16  # the fallback was taken


@pytest.fixture(scope="module")
def city():
    return sample_world("city", 0)


def test_city_is_a_thousand_metres_of_thousands_of_towers(city):
    o, cfg = city.obstacles, PRESETS["city"]
    assert len(o.radii) == 3000 and cfg.field_size == 1000.0
    assert np.all((o.centers[:, :2] >= 0) & (o.centers[:, :2] <= 1000.0))
    assert np.all((o.heights >= 10.0) & (o.heights <= 80.0))
    tall = o.heights > 50.0
    assert 0.07 < tall.mean() < 0.13  # the tall-building tail, tall_share = 0.1
    assert np.all((o.radii >= 2.5) & (o.radii <= 7.0))
    xy, r = o.centers[:, :2], o.radii
    for i in range(0, len(r), 500):  # streets: every gap at least min_gap
        d = np.hypot(*(xy[i : i + 500, None] - xy[None]).transpose(2, 0, 1))
        gap = d - r[i : i + 500, None] - r[None]
        gap[np.arange(len(gap)), np.arange(i, i + len(gap))] = np.inf
        assert gap.min() >= cfg.min_gap - 1e-9
    assert city.bounds[5] >= 2 * 80.0  # the workspace holds the tallest towers


def test_a_world_without_a_tail_draws_no_more(city):
    """tall_share = 0 draws nothing more: the other presets' worlds are as before."""
    a = sample_world(WorldConfig(n_obstacles=45), 4)
    b = sample_world(WorldConfig(n_obstacles=45, tall_share=0.0, tall_height=(60.0, 90.0)), 4)
    assert np.array_equal(a.obstacles.heights, b.obstacles.heights)
    assert sample_world("city", 0).obstacles.heights.tolist() == city.obstacles.heights.tolist()
