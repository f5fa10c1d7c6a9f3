"""The proposed method's navigation stack for a baseline ("+nav", issue 21): the rover's route,
the barrier on both commands and the UAV's detour (spec §7.7–7.8), with the same functions and
the same :class:`~mjlos.core.config.ControllerConfig` fields the proposed step uses.

A ``*_nav`` baseline keeps its own LOS strategy and obstacle handling and changes only what the
proposed method has around its own:

- **Route.** With ``config.route`` the rover's goal is the carrot ``route_lookahead`` along its
  A* route (:func:`mjlos.core.step.rover_heading`), and the heading ``t̂_v`` the UAV's spot is
  ahead along is the route's, ``max(lead, route_lookahead)`` on; without, the baseline's own.
- **Detour.** With ``config.detour`` a UAV that makes no headway to its goal for
  ``detour_after`` aims along a planned path round what blocks it
  (:func:`mjlos.core.step.uav_escape`).
- **Barrier.** With ``barrier_rate > 0`` each command the baseline gives is replaced by the
  nearest that keeps every step outside the grown cylinders
  (:func:`mjlos.core.step.uav_barrier`, with the approach allowance;
  :func:`mjlos.core.avoidance.rover_barrier`), as the proposed method's commands are when its
  acceleration is not limited.

What the proposed method adds beyond these (the viewpoint search, the leash and pace,
feed-forward, recovery, the LOS modulation) is its LOS strategy, not scaffolding, and stays out.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mjlos.baselines.common import Frame, no_frame, start_step, uav_spot
from mjlos.core.avoidance import rover_barrier
from mjlos.core.controller import NO_ROUTE, RoutedPolicy
from mjlos.core.jit import njit, records
from mjlos.core.step import (
    STATE,
    Detour,
    carry_detour,
    rover_heading,
    uav_barrier,
    uav_escape,
)
from mjlos.core.vec3 import put

__all__ = ["NavPart", "NavPolicy", "nav_begin", "nav_finish"]


class NavPart(NamedTuple):
    """What a ``+nav`` step carries from :func:`nav_begin` to :func:`nav_finish`."""

    seg: int  # the route segment the rover is projected on
    stuck_time: float  # the UAV's stuck clock [s]
    escape: Detour  # its detour (inactive: none)
    g_u: tuple  # the UAV's goal before the detour [m]


@njit
def nav_begin(x_u_in, x_v_in, tab, route, p, s, cand):
    """``(status, Frame, NavPart)``: :func:`~mjlos.baselines.common.begin_step` with the rover's
    goal and heading along ``route`` (``(K, 3)``; none when K < 2 or ``p.route`` is off) and
    the UAV's goal its detour's aim while it detours; ``s`` the navigation's
    :data:`~mjlos.core.step.STATE` record."""
    x_u, x_v, status = start_step(x_u_in, x_v_in, cand)
    if status:
        none = NavPart(0, 0.0, Detour(x_u, False, np.empty((0, 3)), 0, False), x_u)
        return status, no_frame(x_u, x_v), none
    heading = rover_heading(x_v, (p.goal_v[0], p.goal_v[1], 0.0), route, p, s)
    g_u = uav_spot(x_v, heading.t_hat, p)
    stuck_time, escape = uav_escape(x_u, g_u, tab, p, s)
    frame = Frame(x_u, x_v, escape.aim, heading.aim, heading.t_hat)
    return 0, frame, NavPart(heading.seg, stuck_time, escape, g_u)


@njit
def nav_finish(f: Frame, part: NavPart, tab, p, s, d):
    """The baseline's commands in the record ``d`` through the barrier (``p.barrier_rate > 0``),
    and the navigation's state carried on in ``s``; returns the UAV's command."""
    v_u = uav_barrier(f.x_u, (d.v_u[0], d.v_u[1], d.v_u[2]), tab, p)
    put(d.v_u, v_u)
    put(d.v_v, rover_barrier(f.x_v, (d.v_v[0], d.v_v[1], 0.0), tab, p, p.dt))
    s.route_seg = part.seg
    carry_detour(s, part.stuck_time, part.escape, part.g_u)
    put(s.v_u, v_u)
    s.v_set = True
    return v_u


class NavPolicy(RoutedPolicy):
    """A baseline with the navigation stack, as ``class APFNav(NavPolicy, APF)``: its kernel takes
    the route after the table and the navigation's state record before the baseline's own:
    ``kernel(x_u, x_v, tab, route, params, pp, cfg, *extra, nav, state, cand, out)``."""

    @property
    def _params(self) -> np.ndarray:
        return self._p

    def _route_state(self) -> np.ndarray:
        return self._nav

    def reset(self) -> None:
        """Forget the carried state and the route (planned again at the next step)."""
        super().reset()
        self._nav = records(1, STATE)
        self._nav["v_set"] = True  # at rest, as the proposed controller starts
        self._route = NO_ROUTE

    def compiled_args(self) -> tuple:
        return (self._local, self._route, self._p, self._pp, self._c, *self._args, self._nav,
                self._state, self._cand)  # fmt: skip
