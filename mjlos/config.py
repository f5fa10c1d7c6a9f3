"""Controller configuration: one frozen dataclass whose defaults cite their source.

"Table 3" values are the paper's; "spec §n" values are mjlos's choices where the paper is silent
or wrong (``docs/spec.md``, ``docs/method.md``). Vary with ``dataclasses.replace``.
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass, fields

from mjlos.errors import InputError

__all__ = ["PAPER_OVERRIDES", "TABLE2_ANCHORS", "ControllerConfig", "check_fields"]

TABLE2_ANCHORS = (0.0, 0.2, 0.5, 0.8, 0.99)

_CHOICES = {
    "clearance": ("sdf", "printed"),
    "reference": ("adaptive", "centroid"),
    "blockage": ("exact", "softmin"),
    "uav_goal": ("derived", "independent"),
    "eigen_design": ("table2", "eq35"),
}


def check_fields(obj, choices: dict[str, tuple] | None = None) -> None:
    """Check every field of a config dataclass against its annotation; :class:`InputError` names
    the field, the value and what was expected. ``float`` fields take real numbers (not bools),
    ``int`` fields integers, ``bool`` fields ``True``/``False``, tuples finite numbers."""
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
            if not isinstance(v, tuple) or not all(
                not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x)
                for x in v
            ):
                raise InputError(f"{where}: expected a tuple of finite numbers, got {v!r}")
        elif "float" in hint:
            if v is None and "None" in hint:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"{where}: expected a finite number, got {v!r}")


def _require(obj, names: str, test, expected: str) -> None:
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
    cruise_u: float | None = 2.5  # UAV nominal-field saturation [m/s], spec §7 (None: off)
    cruise_v: float | None = 2.0  # UGV nominal-field saturation [m/s], spec §7 (None: off)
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
    blockage: str = "exact"  # σ_blk from the exact segment test, or eq. 24 "softmin", spec §7
    blockage_buffer: float = 0.5  # cylinders grow by this for the exact σ_blk [m], spec §7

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

    # --- spec §7 additions ---------------------------------------------------------------
    uav_goal: str = "derived"  # UAV goal derived from the UGV ("derived") or fixed
    d_d: float = 20.0  # inter-agent distance setpoint [m], Table 3
    altitude: float = 20.0  # UAV cruise altitude of the derived goal [m], spec §7
    handover_radius: float = 10.0  # derived goal hands over to the final goal within it [m]
    k_d: float = 0.5  # distance-setpoint gain [1/s], eq. 46 (0: Algorithm 1 as printed)
    avoidance: bool = True  # compose the obstacle modulation M^obs, spec §7
    gamma_scale: float = 1.0  # Γ = 1 + sdf/gamma_scale [m]; >= v_max·dt keeps steps outside
    tangent_bias: float = 1.0  # head-on escape gain (tangent bias), spec §7
    away_taper: float = 0.1  # modulation fades out over this range of f̂·n > 0 (moving away)

    # --- Lyapunov diagnostic (eq. 43) ----------------------------------------------------
    k_l: float = 1.0  # eq. 43
    k_o: float = 0.5  # eq. 43

    def __post_init__(self) -> None:
        check_fields(self, _CHOICES)
        _require(
            self,
            "dt mu_u mu_v cruise_u cruise_v v_max_u v_max_v kappa kappa_c eps_c eps_los sigma_c "
            "eps_n eta delta_lambda delta_in delta_out gamma_scale away_taper beta gamma",
            lambda v: v > 0,
            "a number > 0",
        )
        _require(
            self,
            "buffer blockage_buffer d_d altitude handover_radius k_d tangent_bias k_l k_o",
            lambda v: v >= 0,
            "a number >= 0",
        )
        _require(self, "n_samples", lambda v: 2 <= v <= 10_000, "an integer in [2, 10000]")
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
)
