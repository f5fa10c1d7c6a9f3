"""Static figures of mjlos runs (matplotlib's object API, rendered by Agg; no pyplot state).

- :func:`topview`: trajectories among the obstacles seen from above, in the style of the paper's
  Figs. 4, 5 and 9: obstacles as grey discs, turning points (peaks of angular deviation) marked
  × and numbered, stretches where LOS was lost highlighted in red, LOS links drawn at intervals.
- :func:`eigen_figure`: interpolated eigenvalues against Φ̄ (eq. 38; the paper's Fig. 6 and
  Table 2 as markers), with a run's own samples over them.
- :func:`timeseries`: one run against time: Φ̄ and σ_blk, speeds, clearance, eigenvalues, lead.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from mjlos.errors import InputError
from mjlos.experiments.metrics import angular_deviation, turning_points
from mjlos.experiments.runfolder import check_arrays, los_verdict

__all__ = [
    "KINDS",
    "angular_deviation",
    "eigen_curves",
    "eigen_figure",
    "los_lost_spans",
    "save_figure",
    "timeseries",
    "topview",
    "topview_grid",
    "turning_points",
]

KINDS = ("topview", "timeseries", "eigen")
UAV_C, UGV_C = "#1f5fd6", "#f08c14"
LOST_C, CLEAR_C = "#e02020", "#22a64a"
EIG_COLORS = ("#0b2d8f", "#3d7ef0", "#8fb5ff", "#a85000", "#f0a030", "#f5d08a")
EIG_NAMES = tuple(rf"$\lambda_{{{k}}}$" for k in ("u1", "u2", "u3", "v1", "v2", "v3"))
PHI_BAR, SIGMA_BLK = r"$\bar{\Phi}$", r"$\sigma_\mathrm{blk}$"


# --- analysis helpers ----------------------------------------------------------------------------
def los_lost_spans(clear: np.ndarray) -> list[tuple[int, int]]:
    """Row ranges ``[start, stop)`` where ``clear`` is False."""
    lost = ~np.asarray(clear, dtype=bool)
    edges = np.diff(np.concatenate([[0], lost.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def eigen_curves(phi_bar: np.ndarray, config=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The eigenvalue schedule of the core: ``(λ(Φ̄) (n, 5), anchors (M,), Table 2 (M, 5))``.

    The one place this module touches :mod:`mjlos.core.modulation` (eq. 38 with the configured anchor
    designs); columns λ_u1 λ_u2 λ_u3 λ_v1 λ_v2.
    """
    from mjlos.core import modulation
    from mjlos.core.config import ControllerConfig

    cfg = config if config is not None else ControllerConfig()
    anchors = np.asarray(cfg.anchors, dtype=float)
    lam = modulation.interpolate_eigenvalues(
        np.asarray(phi_bar, dtype=float),
        anchors,
        modulation.anchor_designs(cfg),
        cfg.eta,
        cfg.delta_lambda,
    )
    return lam, anchors, np.asarray(modulation.TABLE2_EIGENVALUES)


# --- figures -------------------------------------------------------------------------------------
def _draw_obstacles(ax, world) -> None:
    """The cylinders' footprints: elevated ones dashed, those that appear or move (drawn where
    they are at the end) in red with the time they appear."""
    obs = world.obstacles
    moving = {m.index: m for m in world.motions}
    centers = world.obstacle_state(math.inf)[0] if moving else obs.centers
    for i, (c, r, elevated) in enumerate(zip(centers, obs.radii, obs.centers[:, 2] > 0)):
        face = "#c0392b" if i in moving else "#c9a08a" if elevated else "#b8b8b8"
        ax.add_patch(
            Circle(
                (c[0], c[1]),
                r,
                facecolor=face,
                alpha=0.75,
                edgecolor="#6d6d6d",
                linewidth=0.6,
                linestyle="--" if elevated else "-",
                zorder=1,
                label=("appears / moves" if i == min(moving) else None) if i in moving else None,
            )
        )
        if i in moving and moving[i].appear > 0:
            ax.annotate(f"t = {moving[i].appear:g} s", (c[0], c[1] - r), xytext=(0, -9),
                        textcoords="offset points", ha="center", fontsize=7, color="#7b241c")  # fmt: skip


def _label_spot(p: np.ndarray, path: np.ndarray, placed: list[np.ndarray], dist: float = 7.0):
    """Where a label for the point ``p`` goes, ``dist`` m away: of 12 directions, the one
    farthest from the paths ``(K, 2)`` and from the labels already placed."""
    best, score = p + [dist, dist], -np.inf
    for ang in np.linspace(0.0, 2.0 * np.pi, 12, endpoint=False):
        c = p + dist * np.array([np.cos(ang), np.sin(ang)])
        gap = np.min(np.hypot(*(path - c).T))
        if placed:
            gap = min(gap, 0.6 * np.min(np.hypot(*(np.array(placed) - c).T)))
        if gap > score:
            best, score = c, gap
    return best


def topview(
    world,
    arrays: Mapping[str, np.ndarray],
    *,
    ax=None,
    n_turns: int = 6,
    los_every: int = 40,
    title: str | None = None,
    legend: bool = True,
) -> Figure:
    """Top view of both trajectories among the obstacles (paper Figs. 4, 5, 9)."""
    a = check_arrays(dict(arrays))
    fig = ax.figure if ax is not None else Figure(figsize=(8.8, 7.0), layout="constrained")
    ax = ax if ax is not None else fig.add_subplot()
    _draw_obstacles(ax, world)
    x_u, x_v = a["x_u"], a["x_v"]
    clear = los_verdict(a)
    if los_every > 0:
        idx = np.arange(0, len(x_u), los_every)
        segs = np.stack([x_u[idx, :2], x_v[idx, :2]], axis=1)
        cols = [CLEAR_C if clear is None or clear[i] else LOST_C for i in idx]
        ax.add_collection(
            LineCollection(
                segs,
                colors=cols,
                linewidths=1.6,
                alpha=0.9,
                linestyles=(0, (4, 2)),
                zorder=2,
                label=f"LOS link (every {los_every} steps)",
            )
        )
    if clear is not None:
        for n, (s, e) in enumerate(los_lost_spans(clear)):
            e = min(e + 1, len(x_v))
            for x in (x_u, x_v):
                ax.plot(
                    x[s:e, 0],
                    x[s:e, 1],
                    color=LOST_C,
                    linewidth=6,
                    alpha=0.35,
                    zorder=3,
                    solid_capstyle="round",
                    label="LOS lost" if n == 0 and x is x_u else None,
                )
    # The rover's path wider and below, so a UAV flying right above it still shows.
    ax.plot(x_v[:, 0], x_v[:, 1], color=UGV_C, linewidth=3.2, zorder=4, label="UGV")
    ax.plot(x_u[:, 0], x_u[:, 1], color=UAV_C, linewidth=1.4, zorder=5, label="UAV")
    ends = ((UAV_C, world.start_u, world.goal_u), (UGV_C, world.start_v, world.goal_v))
    for c, start, goal in ends:
        style = {"color": c, "markeredgecolor": "k", "zorder": 6, "linestyle": "none"}
        ax.plot(*start[:2], marker="o", markersize=8, **style)
        ax.plot(*goal[:2], marker="*", markersize=15, **style)
    ax.plot([], [], marker="o", color="w", markeredgecolor="k", linestyle="none", label="start")
    ax.plot(
        [],
        [],
        marker="*",
        color="w",
        markeredgecolor="k",
        markersize=12,
        linestyle="none",
        label="goal",
    )
    turns = turning_points(a, "u", n_turns)
    placed: list[np.ndarray] = []
    path = np.vstack([x_u[:, :2], x_v[:, :2]])
    for i, k in enumerate(turns, 1):
        p = x_u[k, :2]
        ax.plot(*p, marker="x", color="k", markersize=9, markeredgewidth=2, zorder=7,
                linestyle="none", label="turning point (UAV)" if i == 1 else None)  # fmt: skip
        at = _label_spot(p, path, placed)
        placed.append(at)
        ax.annotate(
            f"Turn {i}",
            p,
            xytext=at,
            textcoords="data",
            fontsize=8,
            zorder=8,
            ha="center",
            va="center",
            bbox={"boxstyle": "round,pad=0.2", "fc": "w", "alpha": 0.9, "lw": 0.4},
            arrowprops={"arrowstyle": "-", "lw": 0.7, "color": "k"},
        )
    x0, x1, y0, y1 = world.bounds[:4]
    pts = np.vstack([x_u[:, :2], x_v[:, :2], world.obstacles.centers[:, :2]])
    pad = 14.0  # room for the largest discs around their centres
    ax.set_xlim(max(x0, pts[:, 0].min() - pad), min(x1, pts[:, 0].max() + pad))
    ax.set_ylim(max(y0, pts[:, 1].min() - pad), min(y1, pts[:, 1].max() + pad))
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.set_title(title if title is not None else "Top view")
    if legend:
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    return fig


def topview_grid(world, runs: Mapping[str, Mapping[str, np.ndarray]], n_turns: int = 0) -> Figure:
    """One top view per run, side by side (paper Fig. 9: one panel per algorithm)."""
    if not runs:
        raise InputError("runs: expected at least one run")
    fig = Figure(figsize=(5.0 * len(runs) + 1.6, 5.2), layout="constrained")
    axes = fig.subplots(1, len(runs), squeeze=False)[0]
    for i, (ax, (name, arrays)) in enumerate(zip(axes, runs.items())):
        topview(world, arrays, ax=ax, n_turns=n_turns, title=name, legend=i == len(runs) - 1)
    return fig


def eigen_figure(arrays: Mapping[str, np.ndarray] | None = None, config=None) -> Figure:
    """λ(Φ̄) for Φ̄ ∈ [0, 0.995] (eq. 38), Table 2 at the anchors, and a run's samples if given."""
    phi = np.linspace(0.0, 0.995, 400)
    lam, anchors, table2 = eigen_curves(phi, config)
    fig = Figure(figsize=(7.5, 4.8), layout="constrained")
    ax = fig.add_subplot()
    for m in anchors:
        ax.axvline(m, color="0.75", linewidth=0.8, linestyle=":", zorder=0)
    for j in range(lam.shape[1]):
        ax.plot(
            phi,
            lam[:, j],
            color=EIG_COLORS[j],
            linewidth=2,
            label=f"{EIG_NAMES[j]} (eq. 38)",
            zorder=2,
        )
        ax.plot(
            anchors,
            table2[:, j],
            linestyle="none",
            marker="o",
            markersize=7,
            markerfacecolor="w",
            markeredgecolor=EIG_COLORS[j],
            markeredgewidth=1.6,
            zorder=5,
        )
    ax.plot(
        [],
        [],
        linestyle="none",
        marker="o",
        markerfacecolor="w",
        markeredgecolor="k",
        label="Table 2",
    )
    if arrays is not None and "phi_bar" in arrays:
        p = np.asarray(arrays["phi_bar"])
        for col, off in (("eig_u", 0), ("eig_v", 3)):
            if col in arrays:
                e = np.asarray(arrays[col])
                for j in range(2 if off else 3):
                    ax.scatter(
                        p,
                        e[:, j],
                        s=4,
                        color="0.1",
                        alpha=0.2,
                        linewidths=0,
                        zorder=4,
                        label="this run's steps" if off == 0 and j == 0 else None,
                    )
    ax.set_xlabel(f"normalised LOS assessment {PHI_BAR}")
    ax.set_ylabel("eigenvalue λ")
    ax.set_xlim(-0.02, 1.0)
    ax.set_title(f"Modulation eigenvalues vs {PHI_BAR} (anchors dotted)")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)
    return fig


def _panel_los(ax, t: np.ndarray, a: Mapping[str, np.ndarray]) -> None:
    if "phi_bar" in a:
        ax.plot(t, a["phi_bar"], color="k", linewidth=1.4, label=PHI_BAR)
    if "sigma_blk" in a:
        ax.plot(t, a["sigma_blk"], color=LOST_C, linewidth=1.0, label=SIGMA_BLK)
    ax.set_ylabel("LOS metric")
    ax.set_ylim(-0.03, 1.03)


def _panel_speed(ax, t: np.ndarray, a: Mapping[str, np.ndarray]) -> None:
    for col, c, name in (("v_u", UAV_C, "UAV"), ("v_v", UGV_C, "UGV")):
        if col in a:
            ax.plot(t, np.linalg.norm(a[col], axis=1), color=c, linewidth=1.4, label=f"|v| {name}")
        f = "f_" + col[-1]
        if f in a:
            ax.plot(t, np.linalg.norm(a[f], axis=1), color=c, linewidth=0.9, linestyle="--",
                    label=f"|f| {name} (nominal)")  # fmt: skip
    ax.set_ylabel("speed [m/s]")


def _panel_clearance(ax, t: np.ndarray, a: Mapping[str, np.ndarray]) -> None:
    lines = (
        ("clearance_u", UAV_C, "UAV"),
        ("clearance_v", UGV_C, "UGV"),
        ("delta_los_min", CLEAR_C, r"LOS segment $\Delta_\mathrm{LOS}^\mathrm{min}$"),
    )
    for col, c, name in lines:
        if col in a:
            ax.plot(t, a[col], color=c, linewidth=1.3, label=name)
    ax.axhline(0.0, color="k", linewidth=0.7)
    ax.set_ylabel("clearance [m]")


def _panel_eig(ax, t: np.ndarray, a: Mapping[str, np.ndarray]) -> None:
    for col, off in (("eig_u", 0), ("eig_v", 3)):
        if col in a:
            for j in range(3):
                ax.plot(t, a[col][:, j], color=EIG_COLORS[off + j], linewidth=1.2,
                        label=EIG_NAMES[off + j])  # fmt: skip
    ax.set_ylabel("eigenvalue λ")


def _panel_lead(ax, t: np.ndarray, a: Mapping[str, np.ndarray]) -> None:
    if "lead" in a:
        ax.plot(t, a["lead"], color="#7a3cc8", linewidth=1.4, label="UAV lead")
    ax.plot(t, np.linalg.norm(a["x_u"] - a["x_v"], axis=1), color="0.4", linewidth=1.0,
            label="separation")  # fmt: skip
    if "e_d" in a:
        ax.plot(t, a["e_d"], color="#c83c8c", linewidth=1.0, linestyle="--", label="e_d")
    ax.set_ylabel("distance [m]")


# The time-series panels, top to bottom: the columns any one of which shows it (none: always).
_PANELS = (
    (("phi_bar", "sigma_blk", "phi_los"), _panel_los),
    (("v_u", "v_v"), _panel_speed),
    (("clearance_u", "clearance_v", "delta_los_min"), _panel_clearance),
    (("eig_u", "eig_v"), _panel_eig),
    ((), _panel_lead),
)


def timeseries(arrays: Mapping[str, np.ndarray], title: str | None = None) -> Figure:
    """One run against time: Φ̄/σ_blk, speeds, clearance, eigenvalues, lead (panels that have data).

    LOS-lost stretches are shaded red in every panel.
    """
    a = check_arrays(dict(arrays))
    t = a["t"]
    panels = [draw for cols, draw in _PANELS if not cols or any(k in a for k in cols)]
    fig = Figure(figsize=(8.5, 1.9 * len(panels) + 0.6), layout="constrained")
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    clear = los_verdict(a)
    spans = los_lost_spans(clear) if clear is not None else []
    for ax, draw in zip(axes, panels):
        for n, (s, e) in enumerate(spans):
            ax.axvspan(t[s], t[min(e, len(t) - 1)], color=LOST_C, alpha=0.15, linewidth=0,
                       label="LOS lost" if n == 0 else None)  # fmt: skip
        draw(ax, t, a)
        ax.grid(True, linewidth=0.3, alpha=0.5)
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8, frameon=False)
    axes[-1].set_xlabel("time [s]")
    axes[-1].set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1)
    if title:
        fig.suptitle(title)
    return fig


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = 150) -> Path:
    """Write ``fig`` to ``path`` (.png, .svg or .pdf)."""
    p = Path(path)
    if p.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise InputError(f"--out: expected a .png, .svg or .pdf file, got {str(p)!r}")
    if not p.parent.is_dir():
        raise InputError(f"--out: folder {str(p.parent)!r} does not exist")
    fig.savefig(p, dpi=dpi)
    return p
