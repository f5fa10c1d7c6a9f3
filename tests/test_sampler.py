"""The bucketed sampler (spec §7.10, 7.11) decides exactly as the check against every cylinder."""

import hashlib
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mjlos.core.free_nodes as F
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
    head, nxt, cell, nx = _buckets(cfg, xy)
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
    free, span = F._free_rows(g, centre, need)
    assert free.sum() == len(ix)
    assert np.array_equal(free, np.bincount(iy, minlength=len(g)))  # row by row
    for pick in {0, len(ix) // 3, len(ix) - 1} if len(ix) else ():
        assert F._free_node(g, centre, need, free, span, pick) == (ix[pick], iy[pick])


def _buckets(cfg, xy):
    """Each cell's cylinders as linked lists, as _place_all keeps them."""
    cell, nx = W._cells(cfg)
    head, nxt = np.full(nx * nx, -1), np.full(len(xy), -1)
    for k, (x, y) in enumerate(xy):
        b = F._bucket(x, y, cell, nx)
        nxt[k], head[b] = head[b], k
    return head, nxt, cell, nx


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 40), on_nodes=st.booleans(),
       later=st.integers(0, 8), drop=st.floats(0.0, 1.5))  # fmt: skip
def test_listed_free_nodes_are_the_brute_forces(seed, n, on_nodes, later, drop):
    """The list drawn for radii from ``floor`` on, with ``later`` cylinders placed after it
    (lowering the clearances near them), then classified for ``r``: the free nodes of the dense
    grid, in order, and the same picks. On-node centres and radii make clearances tie with r."""
    _, cfg, xy, rad, keep, r = _scene(seed, n, on_nodes)
    r = round(r * 4) / 4 if on_nodes else r  # nodes at exactly the need: ties
    floor = r - (round(drop * 4) / 4 if on_nodes else drop)
    g = np.arange(0.0, cfg.field_size + 1e-9, W._GRID)
    first = max(n - later, 0)
    ok, s_ix, s_t, row_ptr = F._set_build(g, keep, cfg.keep_out, xy, rad, first, floor,
                                          r + F._SET_MARGIN, cfg.min_gap, 1 << 20)  # fmt: skip
    assert ok
    for q in range(first, n):
        F._set_lower(g, 1.0 / W._GRID, s_ix, s_t, row_ptr, xy[q, 0], xy[q, 1], rad[q] + cfg.min_gap,
                     r + F._SET_MARGIN)  # fmt: skip
    head, nxt, cell, nx = _buckets(cfg, xy)
    free = np.empty(len(s_t), np.uint8)
    n_free = F._set_classify(g, s_ix, s_t, free, row_ptr, r, floor, keep, cfg.keep_out, xy, rad,
                             head, nxt, cell, nx, cfg.min_gap)  # fmt: skip
    ix, iy = _fallback_brute(r, keep, cfg, xy, rad)
    kept = row_ptr[-1]
    listed_iy = np.repeat(np.arange(len(g)), np.diff(row_ptr))
    on = free[:kept].astype(bool)
    assert n_free == len(ix)
    assert np.array_equal(s_ix[:kept][on], ix) and np.array_equal(listed_iy[on], iy)
    for pick in {0, len(ix) // 2, len(ix) - 1} if len(ix) else ():
        k, row = F._set_pick(free, row_ptr, pick)
        assert (s_ix[k], row) == (ix[pick], iy[pick])
    over = max(len(s_t) - 1, 0)  # one node short (or a limit of 0): refused
    assert not F._set_build(g, keep, cfg.keep_out, xy, rad, first, floor, r, cfg.min_gap, over)[0]


@settings(max_examples=200, deadline=None)
@given(v=st.floats(-10.0, 80.0) | st.integers(-40, 400).map(lambda k: k * W._GRID),
       side=st.sampled_from([20.0, 37.3, 60.0]))  # fmt: skip
def test_nodes_below_is_numpys_searchsorted(v, side):
    """The fallback's spans count the grid's nodes below a value by arithmetic, then check."""
    g = np.arange(0.0, side + 1e-9, W._GRID)
    assert F._nodes_below(g, v, 1.0 / W._GRID) == np.searchsorted(g, v)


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


def test_the_list_and_the_sweep_draw_the_same_worlds(monkeypatch):
    """Dense seeds that take the fallback, and crowded fields that take it hundreds of times and
    find no room in some attempts (then drawn again), drawn with the list and with a sweep of
    the whole grid at every fallback (no list allowed): the same worlds."""
    crowded = [replace(PRESETS["dense"], n_obstacles=n, field_size=side, goal_v=(side, side))
               for n, side in ((500, 300.0), (130, 150.0))]  # fmt: skip
    cases = [("dense", s) for s in FALLBACK_WORLDS] + [(crowded[0], 0), (crowded[0], 1),
                                                       (crowded[1], 1)]  # fmt: skip
    drawn = [sample_world(p, s) for p, s in cases]
    calls = []
    real = W._centres
    monkeypatch.setattr(W, "_centres", lambda *a: calls.append(real(*a)) or calls[-1])
    monkeypatch.setattr(W, "MAX_SET_NODES", 0)
    for (p, s), before in zip(cases, drawn):
        w = sample_world(p, s)
        assert np.array_equal(w.obstacles.centers, before.obstacles.centers), (p, s)
        assert w.meta["attempt"] == before.meta["attempt"]
    assert sum(fallbacks for _, fallbacks in calls) > 500
    assert max(w.meta["attempt"] for w in drawn) == 2  # attempts that found no room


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
