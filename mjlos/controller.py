"""The LOS-maintaining modulation controller (Algorithm 1 with the SPEC §7 additions).

``Controller.step(x_u, x_v)`` returns the UAV and UGV velocity commands and a
:class:`Diagnostics` view. Two backends compute the same step: ``"numba"`` (default, one compiled
kernel, :mod:`mjlos._kernel`) and ``"numpy"`` (:func:`step_reference`, the readable transcription
of the equations that the kernel is tested against).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from mjlos.avoidance import modulate_obstacles
from mjlos.config import ControllerConfig
from mjlos.fields import (
    ahead_push,
    brake_keep,
    derived_uav_goal,
    distance_term,
    nominal_field,
    recovery_terms,
    ugv_forward,
)
from mjlos.geometry import Cylinders, check_outside
from mjlos.los import assess_los
from mjlos.modulation import (
    anchor_designs,
    interpolate_eigenvalues,
    modulation_matrix,
    uav_basis,
    ugv_basis,
)

__all__ = ["ControlOutput", "Controller", "Diagnostics", "step_reference"]

# Layout of the diagnostics vector shared by both backends.
PHI_LOS, PHI_BAR, SIGMA_BLK, SIGMA_F, E_D, LYAPUNOV, DELTA_LOS_MIN, RHO = range(8)
EIG_U = slice(8, 11)
EIG_V = slice(11, 14)
M_U = slice(14, 23)
M_V = slice(23, 32)
GOAL_U = slice(32, 35)
FALLBACK_U, FALLBACK_V, COMPUTE_TIME = 35, 36, 37
N_DIAG = 38


class Diagnostics:
    """Read-only view of one step's diagnostics (a copy of the kernel's output vector)."""

    __slots__ = ("_d",)

    def __init__(self, data: np.ndarray):
        self._d = data

    phi_los = property(lambda s: float(s._d[PHI_LOS]), doc="Φ_LOS, eq. 22")
    phi_bar = property(lambda s: float(s._d[PHI_BAR]), doc="Φ̄ = Φ/(1+Φ), eq. 36")
    sigma_blk = property(
        lambda s: float(s._d[SIGMA_BLK]), doc="blockage indicator σ_blk, eq. 24 / SPEC §7"
    )
    sigma_f = property(lambda s: float(s._d[SIGMA_F]), doc="ahead hinge σ_f, eq. 5")
    e_d = property(lambda s: float(s._d[E_D]), doc="distance error ‖x_u − x_v‖ − d_d [m], eq. 42")
    lyapunov = property(lambda s: float(s._d[LYAPUNOV]), doc="Lyapunov V, eq. 43")
    delta_los_min = property(lambda s: float(s._d[DELTA_LOS_MIN]), doc="Δ_LOS^min [m], eq. 23")
    rho = property(lambda s: float(s._d[RHO]), doc="UGV brake ρ = tanh(κ σ_blk), eq. 29")
    eig_u = property(lambda s: s._d[EIG_U].copy(), doc="(λ_u1, λ_u2, λ_u3), eq. 38")
    eig_v = property(lambda s: s._d[EIG_V].copy(), doc="(λ_v1, λ_v2, λ_v3 = 1), eq. 38")
    m_u = property(lambda s: s._d[M_U].reshape(3, 3).copy(), doc="M_u, eq. 31")
    m_v = property(lambda s: s._d[M_V].reshape(3, 3).copy(), doc="M_v, eq. 31")
    goal_u = property(lambda s: s._d[GOAL_U].copy(), doc="the UAV goal used this step [m]")
    fallback_u = property(lambda s: bool(s._d[FALLBACK_U]), doc="UAV basis in its fallback")
    fallback_v = property(lambda s: bool(s._d[FALLBACK_V]), doc="UGV basis in its fallback")
    compute_time = property(lambda s: float(s._d[COMPUTE_TIME]), doc="controller compute time [s]")

    def as_array(self) -> np.ndarray:
        return self._d.copy()

    def __repr__(self) -> str:
        return f"Diagnostics(phi_bar={self.phi_bar:.4f}, sigma_blk={self.sigma_blk:.4f}, e_d={self.e_d:.3f})"


class ControlOutput(NamedTuple):
    v_u: np.ndarray  # (3,) UAV velocity command [m/s]
    v_v: np.ndarray  # (3,) UGV velocity command [m/s], v_v[2] == 0
    diagnostics: Diagnostics


def _saturate(v: np.ndarray, v_max: float) -> np.ndarray:
    n = float(np.sqrt(v @ v))
    return v * (v_max / n) if n > v_max else v


def check_positions(x_u: np.ndarray, x_v: np.ndarray) -> None:
    """The ``ValueError`` both backends raise for positions the step cannot use."""
    for name, x in (("x_u", x_u), ("x_v", x_v)):
        if x.shape != (3,):
            raise ValueError(f"{name}: expected shape (3,), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"{name}: must be finite, got {x.tolist()}")
    if np.array_equal(x_u, x_v):
        raise ValueError(
            f"x_u, x_v: UAV and UGV at the same point {x_u.tolist()}; the LOS segment is undefined"
        )


def step_reference(
    x_u: np.ndarray,
    x_v: np.ndarray,
    goal_u: np.ndarray,
    goal_v: np.ndarray,
    obstacles: Cylinders,
    config: ControllerConfig,
    designs: np.ndarray,
    fallback: tuple[bool, bool] = (False, False),
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[bool, bool]]:
    """One controller step in plain numpy: ``(v_u, v_v, diagnostics (N_DIAG,), new fallback)``."""
    cfg = config
    x_u = np.asarray(x_u, dtype=float)
    x_v = np.array([x_v[0], x_v[1], 0.0], dtype=float)
    t_hat = ugv_forward(x_v, goal_v)  # eq. 3
    if cfg.uav_goal == "derived":
        g_u = derived_uav_goal(
            x_v, goal_v, goal_u, t_hat, cfg.d_d, cfg.altitude, cfg.handover_radius
        )
    else:
        g_u = np.asarray(goal_u, dtype=float)
    los = assess_los(x_u, x_v, obstacles, cfg)  # eqs. 10-24
    f_u = nominal_field(x_u, g_u, cfg.mu_u, cfg.cruise_u)  # eq. 1
    f_ahead, sigma_f = ahead_push(x_u, x_v, t_hat)  # eqs. 4-6
    f_d, e_d = distance_term(x_u, x_v, cfg.d_d, cfg.k_d)  # SPEC §7
    f_u = f_u + f_ahead + f_d  # eq. 7
    f_v = nominal_field(x_v, goal_v, cfg.mu_v, cfg.cruise_v)
    f_rec, rho = recovery_terms(
        los.delta_min, los.x_c, obstacles, los.sigma_blk, cfg.kappa, cfg.mu_u, cfg.eps_n
    )  # eqs. 25-29
    f_u = f_u + f_rec
    f_v = brake_keep(cfg.kappa * los.sigma_blk) * f_v  # (1 − ρ) f_v, eq. 29
    lam = interpolate_eigenvalues(los.phi_bar, cfg.anchors, designs, cfg.eta, cfg.delta_lambda)
    e_u, fb_u = uav_basis(x_u, x_v, g_u, fallback[0], cfg.delta_in, cfg.delta_out)
    e_v, fb_v = ugv_basis(x_u, x_v, t_hat, fallback[1], cfg.delta_in, cfg.delta_out)
    eig_u = lam[:3]
    eig_v = np.array([lam[3], lam[4], 1.0])
    m_u = modulation_matrix(e_u, eig_u)  # eq. 31
    m_v = modulation_matrix(e_v, eig_v)
    v_u = m_u @ f_u  # eq. 30
    v_v = m_v @ f_v
    if cfg.avoidance:
        args = (cfg.buffer, cfg.gamma_scale, cfg.tangent_bias, cfg.away_taper)
        v_u = modulate_obstacles(x_u, v_u, obstacles, *args, planar=False)
        v_v = modulate_obstacles(x_v, v_v, obstacles, *args, planar=True)
    v_u = _saturate(v_u, cfg.v_max_u)
    v_v = _saturate(v_v, cfg.v_max_v)
    v_v[2] = 0.0
    e_u_err = x_u - g_u
    e_v_err = x_v - goal_v
    lyap = 0.5 * (
        e_u_err @ e_u_err + e_v_err @ e_v_err + cfg.k_l * e_d**2 + cfg.k_o * los.sigma_blk**2
    )
    diag = np.zeros(N_DIAG)
    diag[PHI_LOS] = los.phi_los
    diag[PHI_BAR] = los.phi_bar
    diag[SIGMA_BLK] = los.sigma_blk
    diag[SIGMA_F] = sigma_f
    diag[E_D] = e_d
    diag[LYAPUNOV] = lyap
    diag[DELTA_LOS_MIN] = los.delta_los_min
    diag[RHO] = rho
    diag[EIG_U] = eig_u
    diag[EIG_V] = eig_v
    diag[M_U] = m_u.ravel()
    diag[M_V] = m_v.ravel()
    diag[GOAL_U] = g_u
    diag[FALLBACK_U] = fb_u
    diag[FALLBACK_V] = fb_v
    return v_u, v_v, diag, (fb_u, fb_v)


class Controller:
    """The proposed controller as one policy: ``reset()``, then ``step(x_u, x_v)`` each period.

    Args:
      obstacles: the cylinders (true radii; the config's buffer inflates them).
      goal_u, goal_v: final UAV and UGV goals (3,) m; the UGV goal's z must be 0.
      config: a :class:`ControllerConfig` (``ControllerConfig.paper()`` for Algorithm 1 as printed).
      backend: ``"numba"`` (default, compiled) or ``"numpy"`` (reference).
    """

    def __init__(
        self,
        obstacles: Cylinders,
        goal_u: np.ndarray,
        goal_v: np.ndarray,
        config: ControllerConfig | None = None,
        backend: str = "numba",
    ):
        if backend not in ("numba", "numpy"):
            raise ValueError(f"backend: expected 'numba' or 'numpy', got {backend!r}")
        if not isinstance(obstacles, Cylinders):
            raise ValueError(
                f"obstacles: expected mjlos.geometry.Cylinders, got {type(obstacles).__name__}"
            )
        self.config = config if config is not None else ControllerConfig()
        self.obstacles = obstacles
        self.goal_u = np.array(goal_u, dtype=float)
        self.goal_v = np.array(goal_v, dtype=float)
        for name, g in (("goal_u", self.goal_u), ("goal_v", self.goal_v)):
            if g.shape != (3,) or not np.all(np.isfinite(g)):
                raise ValueError(f"{name}: expected 3 finite numbers, got {g.tolist()}")
        if self.goal_v[2] != 0.0:
            raise ValueError(
                f"goal_v: the rover's goal must lie on z = 0, got z = {self.goal_v[2]}"
            )
        check_outside("goal_u", self.goal_u, obstacles, self.config.buffer, planar=False)
        check_outside("goal_v", self.goal_v, obstacles, self.config.buffer, planar=True)
        self.backend = backend
        self.designs = np.ascontiguousarray(anchor_designs(self.config), dtype=float)
        self._fallback = (False, False)
        if backend == "numba":
            from mjlos import _kernel  # imported here: _kernel itself imports this module

            self._kernel = _kernel.make_step(
                self.config, obstacles, self.goal_u, self.goal_v, self.designs
            )

    @classmethod
    def from_world(
        cls, world, config: ControllerConfig | None = None, backend: str = "numba"
    ) -> Controller:
        return cls(world.obstacles, world.goal_u, world.goal_v, config, backend)

    def reset(self) -> None:
        """Forget the basis hysteresis state (both bases start in their primary branch)."""
        self._fallback = (False, False)
        if self.backend == "numba":
            self._kernel.reset()

    def step(self, x_u: np.ndarray, x_v: np.ndarray) -> ControlOutput:
        """Velocity commands for the UAV at ``x_u`` and the UGV at ``x_v`` ((3,) m each).

        The UGV position is projected to z = 0. Raises ``ValueError`` for non-finite or
        coincident positions.
        """
        t0 = time.perf_counter()
        if self.backend == "numba":
            v_u, v_v, diag = self._kernel.step(x_u, x_v)
        else:
            x_u = np.asarray(x_u, dtype=float)
            x_v = np.asarray(x_v, dtype=float)
            check_positions(x_u, np.array([x_v[0], x_v[1], 0.0]) if x_v.shape == (3,) else x_v)
            v_u, v_v, diag, self._fallback = step_reference(
                x_u,
                x_v,
                self.goal_u,
                self.goal_v,
                self.obstacles,
                self.config,
                self.designs,
                self._fallback,
            )
        diag[COMPUTE_TIME] = time.perf_counter() - t0
        return ControlOutput(v_u, v_v, Diagnostics(diag))
