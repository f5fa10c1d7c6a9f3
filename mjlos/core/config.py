"""Controller configuration: one frozen dataclass, each field declared once (:mod:`mjlos.core.declare`).

Each field's declaration holds its default, unit, range, source and group; its validation, its
place in the compiled record (:data:`mjlos.core.params.PARAMS`) and its row in
``docs/parameters.md`` (``mjlos params``) are generated from it. "Table 3" values are the paper's;
"spec §n" values are mjlos's choices where the paper is silent or wrong (``docs/spec.md``,
``docs/method.md``). Vary with ``dataclasses.replace``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

from mjlos.core.declare import MAX_NUMBER, Items, check_fields, require, setting, validate
from mjlos.errors import InputError

__all__ = [
    "MAX_NUMBER",
    "NAVIGATION_OFF",
    "PAPER_OVERRIDES",
    "TABLE2_ANCHORS",
    "ControllerConfig",
    "check_fields",
    "distance_setpoint",
    "require",
]

TABLE2_ANCHORS = (0.0, 0.2, 0.5, 0.8, 0.99)

# the groups, in the order of the method's parts (docs/parameters.md keeps this order)
_FIELDS = functools.partial(setting, group="fields")
_LOS = functools.partial(setting, group="LOS")
_MOD = functools.partial(setting, group="modulation")
_MISSION = functools.partial(setting, group="mission")
_SEARCH = functools.partial(setting, group="search")
_PACE = functools.partial(setting, group="pace and recovery")
_ROUTE = functools.partial(setting, group="route and detour")
_AVOID = functools.partial(setting, group="avoidance")
_SHAPE = functools.partial(setting, group="shaping")
_DIAG = functools.partial(setting, group="diagnostics")
_SCALE = functools.partial(setting, group="scale")

_ANCHOR_TABLE = "Python: the anchor table, mjlos.core.modulation.anchor_designs"
_ROUTE_PLAN = "Python: the route planner, mjlos.core.controller"


def distance_setpoint(lead: float, altitude: float) -> float:
    """``d_d = hypot(ℓ, z)`` [m], the inter-agent distance of a UAV ``lead`` m ahead of the rover
    at ``altitude`` m (spec §7.4; Table 3's 20 m is lead 0 at 20 m: the UAV overhead)."""
    return math.hypot(lead, altitude)


@dataclass(frozen=True)
class ControllerConfig:
    """Every parameter of the proposed controller (Algorithm 1 plus the spec §7 additions); the
    fields' declarations are rendered in ``docs/parameters.md``."""

    # fmt: off
    # --- time and nominal fields ---------------------------------------------------------
    dt: float = _FIELDS(0.1, "s", "> 0", "Table 3", "control period")
    mu_u: float = _FIELDS(1.2, "1/s", "> 0", "eq. 1, Table 3", "UAV nominal field gain")
    mu_v: float = _FIELDS(1.2, "1/s", "> 0", "eq. 1, Table 3", "UGV nominal field gain")
    cruise_u: float | None = _FIELDS(2.5, "m/s", "> 0", "spec §7.3", "UAV nominal-field saturation (None: off)")
    cruise_v: float | None = _FIELDS(2.0, "m/s", "> 0", "spec §7.3", "UGV nominal-field saturation (None: off)")
    v_max_u: float = _FIELDS(4.0, "m/s", "> 0", "Section 3.4", "UAV output speed limit")
    v_max_v: float = _FIELDS(3.0, "m/s", "> 0", "Section 3.4", "UGV output speed limit")

    # --- LOS assessment (eqs. 8-24) -----------------------------------------------------
    buffer: float = _LOS(0.5, "m", ">= 0", "eq. 9", "safety buffer b (the paper gives no value)")
    n_samples: int = _LOS(50, "", "[2, 10000]", "eq. 10, Table 3", "segment samples S")
    kappa: float = _LOS(10.0, "1/m", "> 0", "eq. 14, Table 3", "soft-min sharpness κ")
    kappa_c: float = _LOS(10.0, "1/m", "> 0", "eq. 19, spec §3", "agent-clearance soft-min sharpness κ_c")
    eps_c: float = _LOS(1e-3, "m", "> 0", "eq. 20, spec §3", "agent-clearance regulariser ε_c")
    eps_los: float = _LOS(1e-3, "m", "> 0", "eq. 22, Table 3", "LOS regulariser ε_LOS")
    sigma_c: float = _LOS(10.0, "m", "> 0", "eq. 21, Table 3", "spatial weight scale σ_c")
    eps_n: float = _LOS(1e-6, "m", "> 0", "eq. 27, spec §4", "recovery-normal regulariser ε_n")
    clearance: str = _LOS(
        "sdf", "", ("sdf", "printed"), "eqs. 11-12, spec §3",
        "exact signed distance, or the printed clearance",
        compiled={"printed_clearance": "printed"},
    )
    reference: str = _LOS(
        "adaptive", "", ("adaptive", "centroid"), "eq. 15",
        "the reference point x_c: adaptive, or the centroid (c_u = c_v = 1)",
        compiled={"centroid_reference": "centroid"},
    )
    blockage: str = _LOS(
        "exact", "", ("exact", "softmin"), "eq. 24, spec §7.9",
        "σ_blk from the exact segment test, or eq. 24's soft-min",
        compiled={"softmin_blockage": "softmin"},
    )
    blockage_buffer: float = _LOS(0.0, "m", ">= 0", "spec §7.9", "cylinders grow by this for the exact σ_blk")

    # --- modulation (eqs. 30-38) ---------------------------------------------------------
    anchors: tuple[float, ...] = _MOD(
        TABLE2_ANCHORS, "", Items((1, 64), "[0, 1)", increasing=True), "eq. 37, Table 3",
        "anchor values Φ̄*_m", compiled=_ANCHOR_TABLE,
    )
    eta: float = _MOD(30.0, "", "> 0", "eq. 37, Table 3", "kernel bandwidth η")
    delta_lambda: float = _MOD(1e-3, "", "> 0", "eq. 38, Table 3", "eigenvalue floor δ_λ")
    eigen_design: str = _MOD(
        "table2", "", ("table2", "eq35"), "spec §6, eq. 35",
        "anchor eigenvalues: Table 2's designs, or eq. 35's", compiled=_ANCHOR_TABLE,
    )
    lambda0: tuple[float, ...] = _MOD(
        (1.0, 1.0, 1.0, 1.0, 1.0), "", Items((5, 5), "> 0"), "eq. 35, spec §5",
        "eq. 35's λ0 (u1, u2, u3, v1, v2; the paper gives none)", compiled=_ANCHOR_TABLE,
    )
    alpha: tuple[float, ...] = _MOD(
        (0.5, 0.3, 0.6, 0.4, 0.3), "", Items((5, 5)), "eq. 35, spec §5",
        "eq. 35's α (u1, u2, u3, v1, v2)", compiled=_ANCHOR_TABLE,
    )
    beta: float = _MOD(3.0, "", "> 0", "eq. 35, spec §5", "eq. 35's β", compiled=_ANCHOR_TABLE)
    gamma: float = _MOD(3.0, "", "> 0", "eq. 35, spec §5", "eq. 35's γ", compiled=_ANCHOR_TABLE)
    delta_in: float = _MOD(1e-3, "", "> 0", "eq. 33, spec §5", "basis fallback when ‖p‖ < δ_in")
    delta_out: float = _MOD(1e-2, "", "> 0", "eq. 33, spec §5", "... and back only when ‖p‖ > δ_out (hysteresis)")

    # --- spec §7.4 additions: the mission ------------------------------------------------
    uav_goal: str = _MISSION(
        "search", "", ("search", "ahead", "independent"), "spec §7.4, Algorithm 1",
        "the UAV's goal: the viewpoint search, the spot straight ahead at the lead, or the "
        "fixed final goal (Algorithm 1)",
        compiled={"fixed_uav_goal": "independent", "search": "search"},
    )
    lead: float = _MISSION(10.0, "m", "[0, 1000]", "spec §7.4", "target horizontal lead of the UAV ahead of the rover")
    altitude: float = _MISSION(20.0, "m", "(0, 1000]", "spec §7.4", "UAV cruise altitude; d_d = hypot(lead, altitude)")
    handover_radius: float = _MISSION(10.0, "m", ">= 0", "spec §7.4", "blend into the final UAV goal within it")
    k_d: float = _MISSION(0.5, "1/s", ">= 0", "eq. 46, spec §7.2", "distance-setpoint gain (0: Algorithm 1)")
    feedforward: bool = _MISSION(True, "", None, "spec §7.4", "the UAV goal moves with the rover: add its velocity")
    # --- the viewpoint search (uav_goal="search"), spec §7.5 ---------------------------------
    search_leads: int = _SEARCH(5, "", "[1, 16]", "spec §7.5", "lead levels from the target to 0")
    search_lateral: int = _SEARCH(6, "", "[0, 16]", "spec §7.5", "lateral offsets on each side ...")
    lateral_step: float = _SEARCH(2.0, "m", ">= 0", "spec §7.5", "... this far apart")
    search_climb: float = _SEARCH(0.0, "m", ">= 0", "spec §7.5", "one more altitude this much higher (0: cruise only)")
    los_margin: float = _SEARCH(0.7, "m", ">= 0", "spec §7.5", "horizontal clearance a candidate link must keep ...")
    track_margin: float = _SEARCH(0.0, "s", ">= 0", "spec §7.8", "... plus this times the UAV's tracking error")
    track_time: float = _SEARCH(1.0, "s", "> 0", "spec §7.8", "the tracking error is averaged over about this long")
    predict_steps: int = _SEARCH(6, "", "[1, 64]", "spec §7.5", "the rover's path is predicted this many steps ...")
    predict_dt: float = _SEARCH(0.5, "s", "(0, 5]", "spec §7.5", "... this long each; candidates should see it there")
    w_lead: float = _SEARCH(1.0, "1/m", ">= 0", "spec §7.5", "score per m of lead")
    w_lateral: float = _SEARCH(0.25, "1/m", ">= 0", "spec §7.5", "... minus this per m of lateral offset")
    w_climb: float = _SEARCH(0.1, "1/m", ">= 0", "spec §7.5", "... per m of climb")
    w_move: float = _SEARCH(0.15, "1/m", ">= 0", "spec §7.5", "... per m from the UAV to the spot")
    w_predict: float = _SEARCH(6.0, "", ">= 0", "spec §7.5", "... spread over the predicted path where the spot fails")
    w_transit: float = _SEARCH(20.0, "", ">= 0", "spec §7.5", "... when a link from the way there fails (transit_*)")
    w_reach: float = _SEARCH(8.0, "", ">= 0", "spec §7.5", "... when the straight way there is obstructed")
    w_pace: float = _SEARCH(0.0, "", ">= 0", "spec §7.5", "... if the rover would wait for it there (off)")
    w_keep: float = _SEARCH(5.0, "", ">= 0", "spec §7.5", "... plus this for the current choice (hysteresis)")
    transit_points: int = _SEARCH(4, "", "[0, 16]", "spec §7.5", "links checked on the way to a candidate ...")
    transit_near: float = _SEARCH(2.0, "m", ">= 0", "spec §7.5", "... and one this far along it")
    # --- recovery and the rover's pace, spec §7.6, 7.7 ------------------------------------------
    recovery: bool = _PACE(True, "", None, "spec §7.6", "react to a blocked link: brake, hurry, search for recovery")
    recovery_push: bool = _PACE(False, "", None, "eq. 28", "eq. 28's push along the blocking cylinder's normal")
    brake_timeout: float = _PACE(5.0, "s", ">= 0", "eq. 29, spec §7.6", "the brake holds the rover at most this long")
    recover_time: float = _PACE(1.0, "s", ">= 0", "spec §7.6", "after LOS is back, recovery lasts this long")
    goal_slew: float = _PACE(0.0, "m/s", ">= 0", "spec §7.8", "the goal's offset moves at most this fast (0: jumps)")
    leash_free: float = _PACE(1.5, "m", ">= 0", "spec §7.7", "the rover slows when the UAV is farther from its goal")
    leash_span: float = _PACE(5.0, "m", ">= 0", "spec §7.7", "... down to leash_min this far on")
    leash_min: float = _PACE(0.05, "", "(0, 1]", "spec §7.7", "the least share of its field the leash leaves the rover")
    pace_steps: int = _PACE(2, "", "[0, 64]", "spec §7.7", "slow while the UAV would lose the rover this many steps on")
    # --- the rover's route and the UAV's detour, spec §7.7 -----------------------------------
    route: bool = _ROUTE(True, "", None, "spec §7.7", "the rover aims along a shortest path among grown cylinders")
    route_lookahead: float = _ROUTE(5.0, "m", "(0, 100]", "spec §7.7", "the rover aims this far along its route")
    route_resolution: float = _ROUTE(0.5, "m", "[0.05, 5]", "spec §7.7", "the planning grid")
    route_margin: float = _ROUTE(
        2.0, "m", "(0, 50]", "spec §7.7", "cells this close to a grown cylinder cost more ...",
        compiled=_ROUTE_PLAN,
    )
    route_weight: float = _ROUTE(
        4.0, "", "[0, 1000]", "spec §7.7", "... up to 1 + this times a free one",
        compiled=_ROUTE_PLAN,
    )
    route_shade: float = _ROUTE(
        8.0, "", "[0, 1000]", "spec §7.7", "... and a cell under an elevated occluder this more",
        compiled=_ROUTE_PLAN,
    )
    detour: bool = _ROUTE(True, "", None, "spec §7.7", "the UAV's escape from a local minimum: a planned detour")
    detour_after: float = _ROUTE(0.5, "s", "[0, 60]", "spec §7.7", "no headway this long ...")
    detour_speed: float = _ROUTE(0.3, "m/s", "[0, 10]", "spec §7.7", "... meaning less than this towards the goal ...")
    detour_far: float = _ROUTE(2.0, "m", "[0, 100]", "spec §7.7", "... while farther than this from it")
    detour_lookahead: float = _ROUTE(3.0, "m", "(0, 50]", "spec §7.7", "the UAV aims this far along the detour")
    detour_border: float = _ROUTE(15.0, "m", "(0, 100]", "spec §7.7", "the detour is planned in a window this larger")
    detour_replan: float = _ROUTE(3.0, "m", "[0, 100]", "spec §7.7", "... and kept until its goal has moved this far")
    los_modulation: bool = _MOD(True, "", None, "eqs. 30-38", "shape the fields by the LOS eigenvalues (False: M = I)")
    los_feedback: str = _MOD(
        "current", "", ("current", "predicted"), "eq. 36, Section 3.4",
        "the Φ̄ the eigenvalues follow: the current state's, or Φ̄_pred of the command the "
        "current one gives over H = 3 steps",
        compiled={"predicted_phi": "predicted"},
    )
    # --- the obstacle modulation and the barrier, spec §7.1, 7.8 ----------------------------
    avoidance: bool = _AVOID(True, "", None, "spec §7.1", "compose the obstacle modulation M^obs")
    gamma_scale: float = _AVOID(1.0, "m", "> 0", "spec §7.1", "Γ = 1 + sdf/gamma_scale; >= v_max·dt keeps steps out")
    barrier_rate: float = _AVOID(0.5, "", "[0, 1]", "spec §7.8", "a step closes at most this share of a gap (0: off)")
    tangent_bias: float = _AVOID(1.0, "", ">= 0", "spec §7.1", "head-on escape gain (tangent bias)")
    away_taper: float = _AVOID(0.1, "", "> 0", "spec §7.1", "modulation fades out over this range of f̂·n > 0")
    # --- a UAV that answers late: its commands shaped, spec §7.8 -----------------------------
    approach_accel_u: float = _SHAPE(2.0, "m/s²", ">= 0", "spec §7.8", "the braking it counts on to stop (0: off)")
    response_time_u: float = _SHAPE(0.0, "s", ">= 0", "spec §7.8", "how late it answers a command (0: at once)")
    accel_limit_u: float = _SHAPE(4.0, "m/s²", ">= 0", "spec §7.8", "its commands change at most this fast (0: off)")
    jerk_limit_u: float = _SHAPE(40.0, "m/s³", ">= 0", "spec §7.8", "... their change at most this fast (0: off)")
    recovery_accel_u: float = _SHAPE(6.0, "m/s²", ">= 0", "spec §7.8", "accel_limit_u while the link is blocked")

    # --- Lyapunov diagnostic (eq. 43) ----------------------------------------------------
    k_l: float = _DIAG(1.0, "", ">= 0", "eq. 43", "Lyapunov weight of the distance error e_d²")
    k_o: float = _DIAG(0.5, "", ">= 0", "eq. 43", "Lyapunov weight of the blockage σ_blk²")

    # --- scale: the cylinders a step visits, spec §7.11 -----------------------------------
    local_range: float | None = _SCALE(
        None, "m", "[30, 1e6]", "spec §7.11",
        "a step visits the cylinders within this of the vehicles' box (None: every one)",
        compiled="read in Controller",
    )
    local_slack: float = _SCALE(
        5.0, "m", "(0, 100]", "spec §7.11", "... chosen again once a vehicle has moved this far",
        compiled="read in Controller",
    )
    # fmt: on

    def __post_init__(self) -> None:
        validate(self)  # each field against its declaration
        if self.delta_in >= self.delta_out:
            raise InputError(
                f"ControllerConfig.delta_in: expected < delta_out={self.delta_out}, got {self.delta_in}"
            )
        if self.eigen_design == "table2" and tuple(self.anchors) != TABLE2_ANCHORS:
            raise InputError(
                f"ControllerConfig.anchors: eigen_design='table2' needs the Table 2 anchors "
                f"{TABLE2_ANCHORS}, got {self.anchors!r}; use eigen_design='eq35' for other anchor sets"
            )

    @property
    def d_d(self) -> float:
        """The inter-agent distance setpoint :func:`distance_setpoint` ``(lead, altitude)`` [m]."""
        return distance_setpoint(self.lead, self.altitude)

    @classmethod
    def paper(cls, **overrides) -> ControllerConfig:
        """Algorithm 1 as printed: no spec §7 additions, the printed clearance, eq. 24 blockage."""
        return cls(**{**PAPER_OVERRIDES, **overrides})


# The proposed method's navigation stack (issue 21): the rover's route, the barrier and the UAV's
# detour, off (``proposed_bare``; the baselines' ``*_nav`` variants add the same stack).
NAVIGATION_OFF = dict(route=False, barrier_rate=0.0, detour=False)

# What turns the proposed controller into Algorithm 1 as printed (spec §7 lists each addition).
PAPER_OVERRIDES = dict(
    clearance="printed",
    blockage="softmin",
    uav_goal="independent",
    k_d=0.0,
    cruise_u=None,
    cruise_v=None,
    avoidance=False,
    tangent_bias=0.0,
    feedforward=False,
    recovery_push=True,
    brake_timeout=1e9,
    leash_free=1e9,
    pace_steps=0,
    route=False,
    detour=False,
    barrier_rate=0.0,
    approach_accel_u=0.0,
    accel_limit_u=0.0,
    jerk_limit_u=0.0,
    recovery_accel_u=0.0,
)
