"""Figures: the expected axes and artists, real pixels, and the analysis helpers against truth."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.patches import Circle

from mjlos.core.world import sample_world
from mjlos.tools import figure as figure_tool
from mjlos.viz import demo, figures


@pytest.fixture(scope="module")
def world():
    return sample_world("dense", 0)


@pytest.fixture(scope="module")
def arrays(world):
    return demo.straight_run(world, steps=200)


def pixels(fig) -> np.ndarray:
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3]


def labels(ax) -> list[str]:
    return ax.get_legend_handles_labels()[1]


def test_topview_artists(world, arrays):
    fig = figures.topview(world, arrays, n_turns=4, title="t")
    (ax,) = fig.axes
    discs = [p for p in ax.patches if isinstance(p, Circle)]
    assert len(discs) == len(world.obstacles)
    np.testing.assert_allclose(sorted(d.radius for d in discs), sorted(world.obstacles.radii))
    lines = {ln.get_label(): ln for ln in ax.lines}
    np.testing.assert_allclose(lines["UAV"].get_xydata(), arrays["x_u"][:, :2])
    np.testing.assert_allclose(lines["UGV"].get_xydata(), arrays["x_v"][:, :2])
    assert {"UAV", "UGV", "LOS lost", "turning point (UAV)", "start", "goal"} <= set(labels(ax))
    turns = [t for t in ax.texts if t.get_text().startswith("Turn ")]
    assert 1 <= len(turns) <= 4
    # one × per label, each on the UAV's path, each label joined to its own marker
    marks = [ln for ln in ax.lines if ln.get_marker() == "x"]
    assert len(marks) == len(turns)
    for m, t in zip(marks, turns):
        p = m.get_xydata()[0]
        assert np.min(np.hypot(*(arrays["x_u"][:, :2] - p).T)) < 1e-9
        np.testing.assert_allclose(t.xy, p)
        assert np.hypot(*(np.array(t.get_position()) - p)) > 3.0  # set off, on a leader line
    fig.canvas.draw()
    boxes = [t.get_window_extent() for t in turns]
    assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1 :])
    links = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert len(links) == 1 and len(links[0].get_segments()) == len(range(0, 201, 40))
    px = pixels(fig)
    assert px.std() > 20 and len(np.unique(px.reshape(-1, 3), axis=0)) > 50


def test_lost_stretches_match_the_verdict(world, arrays):
    lost = ~arrays["los_ray"]
    spans = figures.los_lost_spans(arrays["los_ray"])
    assert spans  # the fixture's run loses the link (steps 79-122)
    assert sum(e - s for s, e in spans) == lost.sum()
    for s, e in spans:
        assert lost[s:e].all() and (s == 0 or not lost[s - 1]) and (e == len(lost) or not lost[e])
    fig = figures.topview(world, arrays)
    red = [ln for ln in fig.axes[0].lines if ln.get_color() == figures.LOST_C]
    assert len(red) == 2 * len(spans)  # one highlight per vehicle per stretch


def test_turning_points_find_the_corners():
    """An L-shaped and then a Z-shaped path: the turning points are the corners."""
    seg = lambda a, b, n: np.linspace(a, b, n, endpoint=False)  # noqa: E731
    path = np.vstack([
        seg([0, 0, 0], [30, 0, 0], 60), seg([30, 0, 0], [30, 30, 0], 60),
        seg([30, 30, 0], [60, 30, 0], 60), [[60, 30, 0]],
    ])  # fmt: skip
    a = {"t": 0.1 * np.arange(len(path)), "x_u": path, "x_v": path * [1, 1, 0]}
    np.testing.assert_allclose(figures.turning_points(a, "u", n=2), [60, 120], atol=1)
    # with the nominal field recorded, the deviation is the angle between f and v
    f = np.tile([1.0, 0.0, 0.0], (len(path), 1))
    v = f.copy()
    v[100] = [1.0, 1.0, 0.0]
    dev = figures.angular_deviation({**a, "f_u": f, "v_u": v}, "u")
    assert dev[100] == pytest.approx(45.0) and np.count_nonzero(dev) == 1


def test_eigen_figure_follows_eq38_and_table2(arrays):
    fig = figures.eigen_figure(arrays)
    (ax,) = fig.axes
    lam, anchors, table2 = figures.eigen_curves(np.linspace(0.0, 0.995, 400))
    curves = [ln for ln in ax.lines if "eq. 38" in ln.get_label()]
    assert len(curves) == 5
    for j, ln in enumerate(curves):
        np.testing.assert_allclose(ln.get_ydata(), lam[:, j])
    markers = [
        ln for ln in ax.lines if ln.get_marker() == "o" and len(ln.get_xdata()) == len(anchors)
    ]
    assert len(markers) == 5  # Table 2's five eigenvalue columns
    for j, ln in enumerate(markers):
        np.testing.assert_allclose(ln.get_xdata(), anchors)
        np.testing.assert_allclose(ln.get_ydata(), table2[:, j])
    # eq. 38 with the table2 designs gives Table 2 back at the anchors (SPEC §6)
    np.testing.assert_allclose(figures.eigen_curves(anchors)[0], table2, atol=1e-9)
    assert "this run's steps" in labels(ax) and pixels(fig).std() > 20


def test_timeseries_panels(arrays):
    fig = figures.timeseries(arrays, title="x")
    ylabels = [ax.get_ylabel() for ax in fig.axes]
    assert ylabels == ["LOS metric", "speed [m/s]", "clearance [m]", "eigenvalue λ", "distance [m]"]
    eig_ax = fig.axes[3]
    assert len(eig_ax.lines) == 6
    np.testing.assert_allclose(eig_ax.lines[0].get_ydata(), arrays["eig_u"][:, 0])
    assert "LOS lost" in labels(fig.axes[0])
    # a run with positions only still has the distance panel
    bare = {k: arrays[k] for k in ("t", "x_u", "x_v")}
    assert [ax.get_ylabel() for ax in figures.timeseries(bare).axes] == ["distance [m]"]
    assert pixels(fig).std() > 20


@pytest.mark.parametrize("kind", figures.KINDS)
def test_figure_cli(world, arrays, tmp_path, kind):
    run = demo.write_run(tmp_path / "run", world, arrays, {"method": "straight"})
    for ext in ("png", "svg"):
        out = tmp_path / f"{kind}.{ext}"
        assert figure_tool.main([kind, str(run), "--out", str(out)]) == 0
        assert out.stat().st_size > 5000
    with pytest.raises(ValueError, match=r"expected a \.png, \.svg or \.pdf"):
        figure_tool.main([kind, str(run), "--out", str(tmp_path / "x.jpg")])


def test_mjlos_eigen_plot_draws_fig6(tmp_path):
    """``mjlos eigen --plot FILE``: Fig. 6, a non-trivial image."""
    import imageio.v2 as iio

    from mjlos.tools import eigen

    out = tmp_path / "fig6.png"
    assert eigen.main(["--plot", str(out)]) == 0
    img = iio.imread(out)
    assert img.shape[0] > 200 and img.std() > 10
