"""The LOS-maintaining modulation controller (Algorithm 1 with the spec §7 additions) as a policy.

``Controller.step(x_u, x_v)`` returns the UAV and UGV velocity commands and a
:class:`~mjlos.core.diagnostics.Diagnostics` view. The work is one compiled function,
:func:`mjlos.core.step.controller_step`; ``NUMBA_DISABLE_JIT=1`` runs the same code as plain Python.
:class:`CompiledPolicy` is the shell it shares with the baselines (:mod:`mjlos.baselines.common`).
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from mjlos.core.config import ControllerConfig
from mjlos.core.diagnostics import (
    DIAGNOSTICS,
    Diagnostics,
    check_positions,
    raise_for_status,
    vector3,
)
from mjlos.core.geometry import Cylinders, check_outside
from mjlos.core.index import FootprintGrid, box_of
from mjlos.core.jit import pin, records
from mjlos.core.los import controller_table
from mjlos.core.modulation import anchor_table
from mjlos.core.params import pack_params
from mjlos.core.route import plan_route, route_clear
from mjlos.core.step import STATE, controller_step
from mjlos.errors import InputError

__all__ = [
    "NO_ROUTE",
    "CompiledPolicy",
    "ControlOutput",
    "Controller",
    "RecordBlock",
    "RoutedPolicy",
    "policy_inputs",
    "run_kernel",
]

_BLOCK = 512  # diagnostics records allocated at a time
NO_ROUTE = np.zeros((0, 3))  # (the compiled step then aims straight at the goal)


class ControlOutput(NamedTuple):
    v_u: np.ndarray  # (3,) UAV velocity command [m/s]
    v_v: np.ndarray  # (3,) UGV velocity command [m/s], v_v[2] == 0
    diagnostics: Diagnostics


def _goal(g, name: str) -> np.ndarray:
    a = vector3(g, name)
    a.setflags(write=False)
    return a


class RecordBlock:
    """One-record slices of :data:`~mjlos.core.diagnostics.DIAGNOSTICS` for each step, handed out from
    blocks (allocating a structured array costs more than a step); a slice stays valid."""

    def __init__(self, size: int = _BLOCK):
        self._size = size
        self._block = records(size, DIAGNOSTICS)
        self._next = 0

    def next(self) -> np.ndarray:
        if self._next == self._size:
            self._block = records(self._size, DIAGNOSTICS)
            self._next = 0
        self._next += 1
        return self._block[self._next - 1 : self._next]


def check_sized(x_u, x_v) -> None:
    """Both positions have three entries, or the :class:`InputError` naming the bad one."""
    try:
        sized = len(x_u) == 3 and len(x_v) == 3
    except TypeError:  # a scalar, None
        sized = False
    if not sized:
        check_positions(x_u, x_v)  # raises, naming the bad one


def run_kernel(kernel, x_u, x_v, args: tuple, out: np.ndarray, t0: float) -> ControlOutput:
    """A policy's compiled step ``kernel(x_u, x_v, *args, out)``: positions that are not writable
    float64 vectors converted and retried, a nonzero status raised as the :class:`InputError`
    naming it, the compute time since ``t0`` stamped into the record."""
    try:
        status = kernel(x_u, x_v, *args, out)
    except TypeError:  # not writable float64 vectors: convert (copy) and retry
        x_u, x_v = (np.array(x) for x in check_positions(x_u, x_v))
        status = kernel(x_u, x_v, *args, out)
    if status:
        raise_for_status(status, x_u, x_v)
    rec = out[0]
    rec["compute_time"] = time.perf_counter() - t0
    return ControlOutput(out["v_u"][0], out["v_v"][0], Diagnostics(rec))


def _check_cylinders(obstacles) -> None:
    if not isinstance(obstacles, Cylinders):
        raise InputError(
            f"obstacles: expected mjlos.core.geometry.Cylinders, got {type(obstacles).__name__}"
        )


def policy_inputs(obstacles, goal_u, goal_v, config, radius_u=0.0, radius_v=0.0, height_v=0.0):
    """The checked inputs every policy is built from: ``(config, goal_u, goal_v)``, the goals
    read-only (3,) arrays outside the obstacles grown by the vehicles' sizes and the buffer (the
    rover's on z = 0). :class:`InputError` names the first bad one."""
    _check_cylinders(obstacles)
    if config is not None and not isinstance(config, ControllerConfig):
        raise InputError(f"config: expected a ControllerConfig, got {type(config).__name__}")
    for name, r in (("radius_u", radius_u), ("radius_v", radius_v), ("height_v", height_v)):
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not 0 <= r < 1e3:
            raise InputError(f"{name}: expected a number in [0, 1000) m, got {r!r}")
    cfg = config if config is not None else ControllerConfig()
    g_u, g_v = _goal(goal_u, "goal_u"), _goal(goal_v, "goal_v")
    if g_v[2] != 0.0:
        raise InputError(f"goal_v: the rover's goal must lie on z = 0, got z = {g_v[2]}")
    check_outside("goal_u", g_u, obstacles, radius_u + cfg.buffer, planar=False)
    check_outside("goal_v", g_v, obstacles, radius_v + cfg.buffer, True, height_v + cfg.buffer)
    return cfg, g_u, g_v


class CompiledPolicy:
    """A policy whose step is one compiled kernel (the proposed controller, the baselines):
    ``reset()``, then ``step(x_u, x_v)`` each period.

    The constructor checks its inputs (:func:`policy_inputs`) and builds the controller's
    cylinder table; a subclass sets ``kernel``, builds what else its kernel takes in ``_build()``
    (called last) and returns the kernel's arguments between the positions and the record from
    ``compiled_args()``.

    Args:
      obstacles: the cylinders (true radii; the config's buffer inflates them).
      goal_u, goal_v: final UAV and UGV goals (3,) m; the UGV goal's z must be 0.
      config: a :class:`ControllerConfig` (``ControllerConfig.paper()`` for Algorithm 1 as printed).
      radius_u, radius_v: the vehicles' own radii [m]; obstacle avoidance keeps their hulls
        ``buffer`` away from the cylinders.
      height_v: the rover's height [m]: it avoids cylinders based lower than this plus the
        buffer and drives under the others.
    """

    kernel = None

    def __init__(
        self,
        obstacles: Cylinders,
        goal_u,
        goal_v,
        config: ControllerConfig | None = None,
        radius_u: float = 0.0,
        radius_v: float = 0.0,
        height_v: float = 0.0,
    ):
        cfg, self.goal_u, self.goal_v = policy_inputs(
            obstacles, goal_u, goal_v, config, radius_u, radius_v, height_v
        )
        self.config = cfg
        self.obstacles = obstacles
        self.radius_u, self.radius_v = float(radius_u), float(radius_v)
        self.height_v = float(height_v)
        self._table, self._order = controller_table(obstacles)
        self._index_table()
        self._records = RecordBlock()
        self._build()

    @classmethod
    def from_world(cls, world, config: ControllerConfig | None = None, *args, **kwargs):
        """The policy for ``world``'s obstacles and goals; the other arguments the constructor's."""
        return cls(world.obstacles, world.goal_u, world.goal_v, config, *args, **kwargs)

    def _index_table(self) -> None:
        """With ``local_range``, the footprint grid of the table (spec §7.11); the step then
        sees the table cut to the cylinders near the vehicles (:meth:`_choose_local`)."""
        self._grid = None if self.config.local_range is None else FootprintGrid(self._table)
        self._local, self._local_at = self._table, None

    def _choose_local(self, x_u, x_v) -> None:
        """The table cut to the columns within ``local_range + local_slack`` of the vehicles'
        box, kept while each vehicle stays within ``local_slack`` (horizontally, per axis) of
        where it was chosen: it then holds every cylinder within ``local_range`` of their box."""
        try:
            ux, uy, vx, vy = float(x_u[0]), float(x_u[1]), float(x_v[0]), float(x_v[1])
        except (TypeError, ValueError, OverflowError):
            return  # not numbers: the step reports it
        at = self._local_at
        if at is not None and at[0] <= ux <= at[1] and at[2] <= uy <= at[3] and \
                at[4] <= vx <= at[5] and at[6] <= vy <= at[7]:  # fmt: skip
            return
        if not all(map(math.isfinite, (ux, uy, vx, vy))):
            return  # the step reports it
        s = self.config.local_slack
        cols = self._grid.within(box_of(x_u, x_v), self.config.local_range + s)
        self._local = np.ascontiguousarray(self._table[:, cols])
        self._local_at = (ux - s, ux + s, uy - s, uy + s, vx - s, vx + s, vy - s, vy + s)

    def _build(self) -> None:
        """What the kernel takes besides the table, built once the inputs are checked."""

    def set_obstacles(self, obstacles: Cylinders) -> None:
        """The obstacles as they are now (some appeared or moved): the next step sees these."""
        _check_cylinders(obstacles)
        self.obstacles = obstacles
        self._table, self._order = controller_table(obstacles)
        self._index_table()

    def compiled_args(self) -> tuple:
        """The arguments of ``kernel`` after the two positions and before the output record (to
        time or call the compiled step directly)."""
        raise NotImplementedError

    def _pin(self) -> None:
        """Compile ``kernel`` for this policy's argument types (or load it from the cache)."""
        x = np.zeros(3)
        pin(self.kernel, x, x, *self.compiled_args(), records(1, DIAGNOSTICS))

    @property
    def state(self) -> np.void:
        """A copy of the state carried to the next step (the kernel's state record; the
        controller's is a :data:`mjlos.core.step.STATE`)."""
        return self._state[0].copy()

    def _before_step(self, x_u, x_v) -> None:
        """What a step needs before the kernel runs (the controller: a route to follow)."""

    def step(self, x_u, x_v) -> ControlOutput:
        """Velocity commands for the UAV at ``x_u`` and the UGV at ``x_v`` ((3,) m each).

        The UGV position is projected to z = 0. Raises :class:`InputError` for non-finite or
        coincident positions.
        """
        t0 = time.perf_counter()
        out = self._records.next()
        check_sized(x_u, x_v)
        self._before_step(x_u, x_v)
        if self._grid is not None:
            self._choose_local(x_u, x_v)
        return run_kernel(self.kernel, x_u, x_v, self.compiled_args(), out, t0)


class RoutedPolicy(CompiledPolicy):
    """A :class:`CompiledPolicy` whose rover follows a route (:mod:`mjlos.core.route`, spec §7.7)
    planned at the first step after a reset when ``config.route`` is on. The subclass keeps its
    parameter record (:data:`~mjlos.core.params.PARAMS`) in ``_params`` and the record of its
    progress along the route (``route_seg``) in ``_state`` (or says where in
    :meth:`_route_state`), passes ``_route`` to its kernel and sets it to :data:`NO_ROUTE` on
    reset."""

    _route = NO_ROUTE

    @property
    def route(self) -> np.ndarray | None:
        """The rover's route ``(K, 3)`` (:mod:`mjlos.core.route`), planned at the first step after a
        reset; None before that or with ``config.route`` off."""
        return self._route if len(self._route) else None

    def set_obstacles(self, obstacles: Cylinders) -> None:
        """The obstacles as they are now: the next step sees these, and if they block the rover's
        route it is planned again from where the rover is then."""
        super().set_obstacles(obstacles)
        p = self._params[0]
        if len(self._route) and not route_clear(
            self._route, self._table, p["inflate_v"], 0.0, p["top_v"]
        ):
            self._route = NO_ROUTE

    def _plan(self, x_v) -> None:
        cfg, p = self.config, self._params[0]
        start = np.asarray(x_v, dtype=float)
        if not np.all(np.isfinite(start)):
            return  # the step reports it
        planned = plan_route(
            self._table, start, self.goal_v, p["inflate_v"], p["top_v"],
            cfg.route_resolution, cfg.route_margin, cfg.route_weight, cfg.route_shade,
        )  # fmt: skip
        self._route = np.ascontiguousarray(planned)
        self._route_state()["route_seg"] = 0  # progress along the new route

    def _route_state(self) -> np.ndarray:
        """The state record the kernel keeps its progress along the route in (``route_seg``)."""
        return self._state

    def _before_step(self, x_u, x_v) -> None:
        if self.config.route and not len(self._route):
            self._plan(check_positions(x_u, x_v)[1])


class Controller(RoutedPolicy):
    """The proposed controller (Algorithm 1 with the spec §7 additions) as one policy; its
    arguments are :class:`CompiledPolicy`'s."""

    kernel = staticmethod(controller_step)

    def _build(self) -> None:
        cfg = self.config
        self._anchors = anchor_table(cfg)
        self._params = pack_params(
            cfg, self.goal_u, self.goal_v, self.radius_u, self.radius_v, self.height_v
        )
        self._state = records(1, STATE)
        self.reset()
        self._pin()

    def reset(self) -> None:
        """Forget the carried state (both bases back in their primary branch, no viewpoint yet,
        the link never blocked, both vehicles at rest)."""
        self._state[:] = records(1, STATE)
        self._state["clear_time"] = np.inf
        self._state["v_set"] = True  # at rest: the first command is shaped from zero too
        self._route = NO_ROUTE  # planned again from where the rover is at the next step
        self._local_at = None  # the local table is chosen again at the next step (spec §7.11)

    def compiled_args(self) -> tuple:
        """The arguments of :func:`~mjlos.core.step.controller_step` after the two positions and
        before the output record (to time or call the compiled step directly)."""
        return self._local, self._anchors, self._route, self._params, self._state
