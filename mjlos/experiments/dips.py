"""Why the UAV's lead dips (issue 22): each cruise stretch with a lead under half the target,
named by its cause from the episode's diagnostics and checked against exact geometry.

The lead is the metrics' (eq. 4 from the positions, along the rover's goal direction) over the
cruise steps (:func:`mjlos.experiments.metrics.episode_metrics`). A dip is a run of cruise steps with
``lead < ½ target``. Its cause, the first that applies:

- ``start``: it begins at step 0: the mission starts the UAV short of half the lead, or at
  exactly half (``forward``: 5 m ahead of a 10 m target), until it has flown out;
- ``blocked``: the link was blocked in the dip or the ``window`` steps before it; recovery flies
  to the nearest visible spot, whatever its lead;
- ``heading``: the search never chose a spot under half the lead and the lead along the rover's
  own heading (the route's, which the controller uses) stayed at half or more: the rover is
  turning, and the goal direction the metric uses is not where it is going;
- a spot under half the lead was chosen in the window. At that step, of the spots at ½–1.5×
  the target lead and up to ``lateral`` m to either side at the UAV's altitude, placed in the
  goal direction frame as the metric measures the lead:
  - ``necessity``: none fits the UAV and sees the rover with ``margin`` now;
  - ``predicted``: some do now, but none keeps doing so carried along with the rover over the
    next ``ahead`` m of its actual path (3 s at its 2 m/s cruise: by distance, not time, since
    a rover that waits for its scout would otherwise make any spot look lasting);
  - ``transit``: some do, but the straight way from the UAV to each of them loses the link
    (or the hull's room) somewhere along it;
  - ``choice``: one that does can be reached keeping the link: the search preferred a shorter
    spot (its coarser grid, its prediction of the rover's path at cruise speed, its penalties,
    its hysteresis);
- ``catching up``: otherwise; the UAV is on its way to a spot at half the lead or more, after
  its spot moved ahead (a turn, or the end of a short spot).
"""

from __future__ import annotations

import numpy as np

from mjlos.core.geometry import segment_intersects, signed_distance
from mjlos.experiments.metrics import derived_columns

__all__ = ["CAUSES", "classify_dips", "dip_spans", "open_spots", "reachable"]

CAUSES = (
    "start", "blocked", "heading", "necessity", "predicted", "transit", "choice", "catching up"
)  # fmt: skip


def dip_spans(lead: np.ndarray, cruise: np.ndarray, target: float) -> list[tuple[int, int]]:
    """``[(start, end), ...]``, end exclusive: the runs of cruise steps with ``lead < ½ target``."""
    low = np.asarray(cruise, bool) & (np.asarray(lead) < 0.5 * target)
    edges = np.diff(np.concatenate([[0], low.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def _frame(x_v: np.ndarray, goal_v: np.ndarray):
    t = goal_v[:2] - x_v[:2]
    n = np.linalg.norm(t)
    if n < 1e-9:
        return None
    t = t / n
    return t, np.array([-t[1], t[0]])


def open_spots(
    x_v: np.ndarray,
    goal_v: np.ndarray,
    obstacles: list,
    leads: np.ndarray,
    laterals: np.ndarray,
    z: float,
    inflate: float,
    margin: float,
) -> np.ndarray:
    """``(L, B)`` bool: the spot ``(lead, lateral)`` in the goal-direction frame fits a hull of
    ``inflate`` and its link clears every cylinder by ``margin``, at each of the rover's
    positions ``x_v (Q, 3)`` with the obstacles there (``obstacles[q]``, a ``Cylinders``): the
    same spot carried along with the rover."""
    ok = np.ones((len(leads), len(laterals)), bool)
    for xq, cyl in zip(x_v, obstacles):
        if _frame(xq, goal_v) is None:
            break
        c = _spots(xq, goal_v, leads, laterals, z)
        if len(cyl):
            ground = np.broadcast_to(np.array([xq[0], xq[1], 0.0]), c.shape)
            ok &= signed_distance(c, cyl).min(axis=-1) > inflate
            ok &= ~segment_intersects(ground, c, cyl, buffer=margin).any(axis=-1)
    return ok


def _spots(x_v, goal_v, leads, laterals, z) -> np.ndarray:
    """``(L, B, 3)``: the spots ``(lead, lateral)`` at altitude ``z`` in the goal-direction frame
    of the rover at ``x_v``."""
    t, n = _frame(x_v, goal_v)
    a, b = np.meshgrid(leads, laterals, indexing="ij")
    c = np.empty(a.shape + (3,))
    c[..., :2] = x_v[:2] + a[..., None] * t + b[..., None] * n
    c[..., 2] = z
    return c


def reachable(x_u, x_v, spots: np.ndarray, cyl, inflate: float, margin: float, n: int = 5):
    """``(K,)`` bool: the straight way from ``x_u`` to each of ``spots (K, 3)`` keeps a hull of
    ``inflate`` clear and the link to the rover at ``x_v`` clear by ``margin`` at ``n`` evenly
    spaced points along it."""
    f = np.linspace(1.0 / n, 1.0, n)[None, :, None]
    via = x_u + f * (spots[:, None, :] - x_u)  # (K, n, 3)
    if not len(cyl):
        return np.ones(len(spots), bool)
    ground = np.broadcast_to(np.array([x_v[0], x_v[1], 0.0]), via.shape)
    ok = signed_distance(via, cyl).min(axis=-1) > inflate
    ok &= ~segment_intersects(ground, via, cyl, buffer=margin).any(axis=-1)
    return ok.all(axis=1)


def _along(x_v: np.ndarray, k: int, ahead: float, n: int = 7) -> np.ndarray:
    """``n`` rows of ``x_v`` from row ``k`` on, evenly spaced over the next ``ahead`` m of the
    path (or what is left of it)."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(x_v[k:, :2], axis=0), axis=1))])
    rows = np.searchsorted(arc, np.linspace(0.0, min(ahead, arc[-1]), n))
    return k + np.minimum(rows, len(arc) - 1)


def classify_dips(
    traj,
    world,
    target_lead: float,
    inflate: float,
    margin: float,
    goal_tol: float = 1.0,
    window: int = 40,
    ahead: float = 6.0,
    lateral: float = 14.0,
    resolution: float = 0.5,
) -> tuple[int, list[dict]]:
    """``(cruise steps, [one dict per dip])`` of a proposed-controller episode: each dip's
    ``start``, ``steps``, least ``lead``, ``cause`` (:data:`CAUSES`) and the step ``at`` which
    the cause was judged. ``inflate``: the UAV hull's radius plus the avoidance buffer;
    ``margin``: the link clearance asked of a spot (the search's ``los_margin``)."""
    d = traj.diagnostics
    x_v = traj.x_v * [1.0, 1.0, 0.0]
    lead = derived_columns(traj, world)["lead"]
    cruise = np.linalg.norm(world.goal_v[:2] - x_v[:, :2], axis=1) > max(target_lead, goal_tol)
    half = 0.5 * target_lead
    leads = np.arange(half, 3.0 * half + 1e-9, resolution)
    laterals = np.arange(-lateral, lateral + 1e-9, resolution)
    out = []
    for s, e in dip_spans(lead, cruise, target_lead):
        w0 = max(0, s - window)
        spot_lead = d["viewpoint"][w0:e, 0]
        at = int(np.argmin(lead[s:e])) + s
        if s == 0:
            cause = "start"
        elif np.any(d["blocked_time"][w0:e] > 0.0):
            cause = "blocked"
        elif spot_lead.min() >= half:
            cause = "heading" if np.all(d["lead"][s:e] >= half) else "catching up"
        else:
            at = w0 + int(np.argmin(spot_lead))
            z = float(d["goal_u"][at, 2])
            now = open_spots(
                x_v[at : at + 1], world.goal_v, [world.obstacles_at(traj.t[at])],
                leads, laterals, z, inflate, margin,
            )  # fmt: skip
            q = _along(x_v, at, ahead)
            held = open_spots(
                x_v[q], world.goal_v, [world.obstacles_at(traj.t[k]) for k in q],
                leads, laterals, z, inflate, margin,
            )  # fmt: skip
            if held.any():
                c = _spots(x_v[at], world.goal_v, leads, laterals, z)[held]
                cyl = world.obstacles_at(traj.t[at])
                go = reachable(traj.x_u[at], x_v[at], c, cyl, inflate, margin)
                cause = "choice" if go.any() else "transit"
            else:
                cause = "predicted" if now.any() else "necessity"
        out.append(
            {"start": s, "steps": e - s, "lead": float(lead[s:e].min()), "cause": cause, "at": at}
        )
    return int(cruise.sum()), out
