"""Controller configuration: one frozen dataclass whose defaults cite their source.

"Table 3" values are the paper's; "spec §n" values are mjlos's choices where the paper is silent
or wrong (``docs/spec.md``, ``docs/method.md``). Vary with ``dataclasses.replace``.
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass, fields

from mjlos.errors import InputError

__all__ = [
    "MAX_NUMBER",
    "PAPER_OVERRIDES",
    "TABLE2_ANCHORS",
    "ControllerConfig",
    "check_fields",
    "require",
]

TABLE2_ANCHORS = (0.0, 0.2, 0.5, 0.8, 0.99)

_CHOICES = {
    "clearance": ("sdf", "printed"),
    "reference": ("adaptive", "centroid"),
    "blockage": ("exact", "softmin"),
    "uav_goal": ("search", "ahead", "independent"),
    "eigen_design": ("table2", "eq35"),
    "los_feedback": ("current", "predicted"),
}


MAX_NUMBER = 1e9  # every real field lies within ±MAX_NUMBER (1e9 also stands for "never")


def _finite(x) -> bool:
    """A real number (not a bool) within ±:data:`MAX_NUMBER` (so NaN, ±inf, huge ints fail):
    beyond it products of gains and distances overflow and the step has no finite answer."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    return abs(x) <= MAX_NUMBER  # exact for ints; False for NaN


def check_fields(obj, choices: dict[str, tuple] | None = None) -> None:
    """Check every field of a config dataclass against its annotation; :class:`InputError` names
    the field, the value and what was expected. ``float`` fields take real numbers (not bools)
    within ±:data:`MAX_NUMBER`, ``int`` fields integers, ``bool`` fields ``True``/``False``, tuples
    such numbers."""
    cls = type(obj).__name__
    hints = typing.get_type_hints(type(obj))
    for f in fields(obj):
        v = getattr(obj, f.name)
        hint = str(hints[f.name])
        where = f"{cls}.{f.name}"
        if choices and f.name in choices:
            if v not in choices[f.name]:
                raise InputError(f"{where}: expected one of {choices[f.name]}, got {v!r}")
        elif hints[f.name] is bool:
            if not isinstance(v, bool):
                raise InputError(f"{where}: expected True or False, got {v!r}")
        elif hints[f.name] is int:
            if isinstance(v, bool) or not isinstance(v, int):
                raise InputError(f"{where}: expected an integer, got {v!r}")
        elif "tuple" in hint:
            if not isinstance(v, tuple) or not all(_finite(x) for x in v):
                raise InputError(
                    f"{where}: expected a tuple of finite numbers within ±{MAX_NUMBER:g}, got {v!r}"
                )
        elif "float" in hint:
            if v is None and "None" in hint:
                continue
            if not _finite(v):
                raise InputError(
                    f"{where}: expected a finite number within ±{MAX_NUMBER:g}, got {v!r}"
                )


def require(obj, names: str, test, expected: str) -> None:
    """:class:`InputError` naming the first of ``names`` (fields of ``obj``, None skipped) whose
    value fails ``test``."""
    for name in names.split():
        v = getattr(obj, name)
        if v is not None and not test(v):
            raise InputError(f"{type(obj).__name__}.{name}: expected {expected}, got {v!r}")


@dataclass(frozen=True)
class ControllerConfig:
    """Every parameter of the proposed controller (Algorithm 1 plus the spec §7 additions)."""

    # --- time and nominal fields ---------------------------------------------------------
    dt: float = 0.1  # control period [s], Table 3
    mu_u: float = 1.2  # UAV nominal field gain [1/s], eq. 1, Table 3
    mu_v: float = 1.2  # UGV nominal field gain [1/s], eq. 1, Table 3
    cruise_u: float | None = 2.5  # UAV nominal-field saturation [m/s], spec §7.3 (None: off)
    cruise_v: float | None = 2.0  # UGV nominal-field saturation [m/s], spec §7.3 (None: off)
    v_max_u: float = 4.0  # UAV output speed limit [m/s], Section 3.4
    v_max_v: float = 3.0  # UGV output speed limit [m/s], Section 3.4

    # --- LOS assessment (eqs. 8-24) -----------------------------------------------------
    buffer: float = 0.5  # safety buffer b [m], eq. 9 (paper gives no value)
    n_samples: int = 50  # segment samples S, eq. 10, Table 3
    kappa: float = 10.0  # soft-min sharpness κ [1/m], eq. 14, Table 3
    kappa_c: float = 10.0  # agent-clearance soft-min sharpness κ_c [1/m], eq. 19, spec §3
    eps_c: float = 1e-3  # agent-clearance regulariser ε_c [m], eq. 20, spec §3
    eps_los: float = 1e-3  # LOS regulariser ε_LOS [m], eq. 22, Table 3
    sigma_c: float = 10.0  # spatial weight scale σ_c [m], eq. 21, Table 3
    eps_n: float = 1e-6  # recovery-normal regulariser ε_n [m], eq. 27, spec §4
    clearance: str = "sdf"  # "sdf" (exact signed distance) or "printed" (eqs. 11-12), spec §3
    reference: str = "adaptive"  # x_c: "adaptive" (eq. 15) or "centroid" (c_u = c_v = 1)
    blockage: str = "exact"  # σ_blk from the exact segment test, or eq. 24 "softmin", spec §7.9
    blockage_buffer: float = 0.0  # cylinders grow by this for the exact σ_blk [m], spec §7.9

    # --- modulation (eqs. 30-38) ---------------------------------------------------------
    anchors: tuple[float, ...] = TABLE2_ANCHORS  # Φ̄*_m, eq. 37, Table 3
    eta: float = 30.0  # kernel bandwidth η, eq. 37, Table 3
    delta_lambda: float = 1e-3  # eigenvalue floor δ_λ, eq. 38, Table 3
    eigen_design: str = "table2"  # anchor designs: "table2" (spec §6) or "eq35"
    # eq. 35 parameters, used by eigen_design="eq35" (the paper gives none; spec §5).
    # Order: (u1, u2, u3, v1, v2).
    lambda0: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0)
    alpha: tuple[float, ...] = (0.5, 0.3, 0.6, 0.4, 0.3)
    beta: float = 3.0
    gamma: float = 3.0
    delta_in: float = 1e-3  # basis fallback when ‖p‖ < δ_in, eq. 33, spec §5
    delta_out: float = 1e-2  # ... and back only when ‖p‖ > δ_out (hysteresis), spec §5

    # --- spec §7.4 additions: the mission ------------------------------------------------
    # The UAV's goal: "search" (the viewpoint search of forward reconnaissance), "ahead" (the
    # spot straight ahead at the target lead) or "independent" (the fixed final goal, Algorithm 1).
    uav_goal: str = "search"
    lead: float = 10.0  # target horizontal lead of the UAV ahead of the rover [m], spec §7.4
    altitude: float = 20.0  # UAV cruise altitude [m]; d_d = hypot(lead, altitude), spec §7.4
    handover_radius: float = 10.0  # the goal blends into the final UAV goal within it [m]
    k_d: float = 0.5  # distance-setpoint gain [1/s], eq. 46 (0: Algorithm 1 as printed)
    feedforward: bool = True  # the UAV goal moves with the rover: add its velocity, spec §7.4
    # --- the viewpoint search (uav_goal="search"), spec §7.5 ---------------------------------
    search_leads: int = 5  # lead levels from the target down to 0
    search_lateral: int = 6  # lateral offsets on each side ...
    lateral_step: float = 2.0  # ... this far apart [m]
    search_climb: float = 0.0  # one more altitude this much higher [m] (0: cruise only)
    los_margin: float = 0.7  # horizontal clearance a candidate link must keep [m] ...
    track_margin: float = 0.0  # ... plus this times the UAV's measured tracking error [s]
    track_time: float = 1.0  # the tracking error is averaged over about this long [s]
    predict_steps: int = 6  # the rover's path is predicted this many steps ...
    predict_dt: float = 0.5  # ... of this many seconds ahead; candidates should see it there
    w_lead: float = 1.0  # score per m of lead
    w_lateral: float = 0.25  # ... minus this per m of lateral offset
    w_climb: float = 0.1  # ... per m of climb
    w_move: float = 0.15  # ... per m from the UAV to the spot
    w_predict: float = 6.0  # ... spread over the predicted path where the spot stops working
    w_transit: float = 20.0  # ... when a link from the way there fails (transit_*)
    w_reach: float = 8.0  # ... when the straight way there is obstructed
    w_pace: float = 0.0  # ... if the rover would wait for it there (off: docs/reconnaissance.md)
    w_keep: float = 5.0  # ... plus this for the current choice (hysteresis)
    transit_points: int = 4  # links checked on the way to a candidate (w_transit) ...
    transit_near: float = 2.0  # ... and one this far along it [m]
    # --- recovery and the rover's pace, spec §7.6, 7.7 ------------------------------------------
    recovery: bool = True  # react to a blocked link: brake (eq. 29), hurry, search for recovery
    recovery_push: bool = False  # eq. 28's push along the blocking cylinder's normal
    brake_timeout: float = 5.0  # eq. 29 brakes the rover at most this long in a row [s]
    recover_time: float = 1.0  # after LOS is back the search stays in recovery this long [s]
    goal_slew: float = (
        0.0  # the goal's offset from the rover moves at most this fast [m/s] (0: jumps)
    )
    leash_free: float = 1.5  # the rover slows when the UAV is farther than this from its goal [m]
    leash_span: float = 5.0  # ... down to leash_min this much farther on [m]
    leash_min: float = 0.05  # the least share of its field the leash leaves the rover
    pace_steps: int = 2  # the rover slows while the UAV would not see it this many path steps on
    # the rover's route (spec §7.7): its field aims along a shortest path among the grown
    # cylinders instead of straight at the goal, so concave clusters are no trap
    route: bool = True
    route_lookahead: float = 5.0  # the aim is this far along the route past the rover [m]
    route_resolution: float = 0.5  # the planning grid [m]
    route_margin: float = 2.0  # cells this close to a grown cylinder cost more ... [m]
    route_weight: float = 4.0  # ... up to 1 + this times a free one
    route_shade: float = 8.0  # ... and a cell under an elevated occluder this much more
    # the UAV's escape from a local minimum (spec §7.7): no headway for a while -> a planned detour
    detour: bool = True
    detour_after: float = 0.5  # no headway this long [s] ...
    detour_speed: float = 0.3  # ... meaning less than this towards the goal [m/s] ...
    detour_far: float = 2.0  # ... while farther than this from it [m]
    detour_lookahead: float = 3.0  # the UAV aims this far along the detour [m]
    detour_border: float = 15.0  # the detour is planned on a window this much larger [m]
    detour_replan: float = 3.0  # ... and kept until its goal has moved this far [m]
    los_modulation: bool = True  # shape the fields by the LOS eigenvalues (False: M = I)
    # the Φ̄ the eigenvalues follow: the current state's (eq. 36), or "predicted": Φ̄_pred of the
    # command the current one gives, over H = 3 steps (Section 3.4's unified protocol)
    los_feedback: str = "current"
    avoidance: bool = True  # compose the obstacle modulation M^obs, spec §7.1
    gamma_scale: float = 1.0  # Γ = 1 + sdf/gamma_scale [m]; >= v_max·dt keeps steps outside
    # the barrier: a step may close at most this share of the clearance to any grown cylinder
    # (0: off), spec §7.8; it binds where several modulations meet (touching cylinders)
    barrier_rate: float = 0.5
    tangent_bias: float = 1.0  # head-on escape gain (tangent bias), spec §7.1
    away_taper: float = 0.1  # modulation fades out over this range of f̂·n > 0 (moving away)
    # a UAV that answers late: its approach speed is capped so it can stop in time (0: off)
    approach_accel_u: float = 2.0  # the deceleration it can count on [m/s²]
    response_time_u: float = 0.0  # how late it answers a command [s] (0: it follows exactly)
    accel_limit_u: float = 4.0  # ... and its commands change at most this fast [m/s²] (0: off)
    jerk_limit_u: float = 40.0  # ... their change itself at most this fast [m/s³] (0: off)
    recovery_accel_u: float = 6.0  # the acceleration limit while the link is blocked [m/s²]

    # --- Lyapunov diagnostic (eq. 43) ----------------------------------------------------
    k_l: float = 1.0  # eq. 43
    k_o: float = 0.5  # eq. 43

    def __post_init__(self) -> None:
        check_fields(self, _CHOICES)
        require(
            self,
            "dt mu_u mu_v cruise_u cruise_v v_max_u v_max_v kappa kappa_c eps_c eps_los sigma_c "
            "eps_n eta delta_lambda delta_in delta_out gamma_scale away_taper beta gamma track_time",
            lambda v: v > 0,
            "a number > 0",
        )
        require(
            self,
            "buffer blockage_buffer lead handover_radius k_d tangent_bias k_l k_o lateral_step "
            "search_climb los_margin track_margin w_lead w_lateral w_climb w_move w_predict w_transit "
            "w_reach w_pace w_keep "
            "brake_timeout leash_free leash_span transit_near recover_time goal_slew approach_accel_u "
            "response_time_u accel_limit_u jerk_limit_u recovery_accel_u",
            lambda v: v >= 0,
            "a number >= 0",
        )
        require(self, "altitude", lambda v: 0 < v <= 1000, "a number in (0, 1000] m")
        require(self, "lead", lambda v: v <= 1000, "a number in [0, 1000] m")
        require(self, "leash_min", lambda v: 0 < v <= 1, "a number in (0, 1]")
        require(self, "barrier_rate", lambda v: 0 <= v <= 1, "a number in [0, 1]")
        require(self, "route_lookahead", lambda v: 0 < v <= 100, "a number in (0, 100] m")
        require(self, "route_resolution", lambda v: 0.05 <= v <= 5, "a number in [0.05, 5] m")
        require(self, "route_margin", lambda v: 0 < v <= 50, "a number in (0, 50] m")
        require(self, "route_weight", lambda v: 0 <= v <= 1e3, "a number in [0, 1000]")
        require(self, "route_shade", lambda v: 0 <= v <= 1e3, "a number in [0, 1000]")
        require(self, "detour_after", lambda v: 0 <= v <= 60, "a number in [0, 60] s")
        require(self, "detour_speed", lambda v: 0 <= v <= 10, "a number in [0, 10] m/s")
        require(self, "detour_far", lambda v: 0 <= v <= 100, "a number in [0, 100] m")
        require(self, "detour_lookahead", lambda v: 0 < v <= 50, "a number in (0, 50] m")
        require(self, "detour_border", lambda v: 0 < v <= 100, "a number in (0, 100] m")
        require(self, "detour_replan", lambda v: 0 <= v <= 100, "a number in [0, 100] m")
        require(self, "n_samples", lambda v: 2 <= v <= 10_000, "an integer in [2, 10000]")
        require(self, "search_leads", lambda v: 1 <= v <= 16, "an integer in [1, 16]")
        require(self, "search_lateral", lambda v: 0 <= v <= 16, "an integer in [0, 16]")
        require(self, "predict_steps", lambda v: 1 <= v <= 64, "an integer in [1, 64]")
        require(self, "pace_steps", lambda v: 0 <= v <= 64, "an integer in [0, 64]")
        require(self, "transit_points", lambda v: 0 <= v <= 16, "an integer in [0, 16]")
        require(self, "predict_dt", lambda v: 0 < v <= 5, "a number in (0, 5] s")
        if self.delta_in >= self.delta_out:
            raise InputError(
                f"ControllerConfig.delta_in: expected < delta_out={self.delta_out}, got {self.delta_in}"
            )
        a = self.anchors
        if not 1 <= len(a) <= 64 or any(x < 0 or x >= 1 for x in a) or list(a) != sorted(set(a)):
            raise InputError(
                f"ControllerConfig.anchors: expected 1 to 64 increasing values in [0, 1), got {a!r}"
            )
        if self.eigen_design == "table2" and tuple(a) != TABLE2_ANCHORS:
            raise InputError(
                f"ControllerConfig.anchors: eigen_design='table2' needs the Table 2 anchors "
                f"{TABLE2_ANCHORS}, got {a!r}; use eigen_design='eq35' for other anchor sets"
            )
        for name in ("lambda0", "alpha"):
            if len(getattr(self, name)) != 5:
                raise InputError(
                    f"ControllerConfig.{name}: expected 5 values (u1,u2,u3,v1,v2), got {getattr(self, name)!r}"
                )
        if any(x <= 0 for x in self.lambda0):
            raise InputError(f"ControllerConfig.lambda0: expected > 0, got {self.lambda0!r}")

    @property
    def d_d(self) -> float:
        """The inter-agent distance setpoint ``d_d = hypot(lead, altitude)`` [m] (Table 3's 20 m
        is lead 0 at 20 m altitude: the UAV overhead)."""
        return math.hypot(self.lead, self.altitude)

    @classmethod
    def paper(cls, **overrides) -> ControllerConfig:
        """Algorithm 1 as printed: no spec §7 additions, the printed clearance, eq. 24 blockage."""
        return cls(**{**PAPER_OVERRIDES, **overrides})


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
