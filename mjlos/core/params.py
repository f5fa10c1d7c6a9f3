"""The controller's parameters as the compiled code reads them: one typed record.

:data:`PARAMS` is a numpy structured dtype; :func:`pack_params` fills a one-element array of it
from a :class:`~mjlos.core.config.ControllerConfig` and the mission's goals. Compiled functions take
the record (``p = params[0]``) and read fields by name (``p.kappa``); choices become flags and an
unset cruise speed becomes ``inf`` (saturating at ``inf`` changes nothing).
"""

from __future__ import annotations

import numpy as np

from mjlos.core.config import ControllerConfig
from mjlos.core.jit import records

__all__ = ["PARAMS", "pack_params"]

_F, _B, _I = np.float64, np.bool_, np.int64

PARAMS = np.dtype(
    [
        ("dt", _F),
        ("mu_u", _F),
        ("mu_v", _F),
        ("cruise_u", _F),
        ("cruise_v", _F),
        ("v_max_u", _F),
        ("v_max_v", _F),
        ("buffer", _F),
        ("inflate_u", _F),  # UAV: cylinders grow by its radius + buffer for avoidance [m]
        ("inflate_v", _F),  # rover: the same with its footprint radius [m]
        ("top_v", _F),  # rover: it avoids cylinders based below its height + buffer [m]
        ("blockage_buffer", _F),
        ("kappa", _F),
        ("kappa_c", _F),
        ("eps_c", _F),
        ("eps_los", _F),
        ("sigma_c", _F),
        ("eps_n", _F),
        ("printed_clearance", _B),
        ("centroid_reference", _B),
        ("softmin_blockage", _B),
        ("eta", _F),
        ("delta_lambda", _F),
        ("delta_in", _F),
        ("delta_out", _F),
        ("fixed_uav_goal", _B),
        ("search", _B),  # the viewpoint search (else the spot straight ahead)
        ("d_d", _F),
        ("lead", _F),  # target horizontal lead [m]
        ("altitude", _F),
        ("handover_radius", _F),
        ("k_d", _F),
        ("feedforward", _B),
        ("search_leads", _I),
        ("search_lateral", _I),
        ("lateral_step", _F),
        ("search_climb", _F),
        ("los_margin", _F),
        ("track_margin", _F),
        ("track_time", _F),
        ("predict_steps", _I),
        ("predict_dt", _F),
        ("w_lead", _F),
        ("w_lateral", _F),
        ("w_climb", _F),
        ("w_move", _F),
        ("w_predict", _F),
        ("w_transit", _F),
        ("w_reach", _F),
        ("w_pace", _F),
        ("w_keep", _F),
        ("transit_points", _I),
        ("transit_near", _F),
        ("recovery", _B),
        ("recovery_push", _B),
        ("brake_timeout", _F),
        ("recover_time", _F),
        ("goal_slew", _F),
        ("leash_free", _F),
        ("leash_span", _F),
        ("leash_min", _F),
        ("pace_steps", _I),
        ("route", _B),
        ("route_lookahead", _F),
        ("route_resolution", _F),
        ("detour", _B),
        ("detour_after", _F),
        ("detour_speed", _F),
        ("detour_far", _F),
        ("detour_lookahead", _F),
        ("detour_border", _F),
        ("detour_replan", _F),
        ("los_modulation", _B),
        ("predicted_phi", _B),  # eigenvalues from Φ̄_pred (los_feedback="predicted")
        ("avoidance", _B),
        ("approach_accel_u", _F),
        ("response_time_u", _F),
        ("accel_limit_u", _F),
        ("jerk_limit_u", _F),
        ("recovery_accel_u", _F),
        ("gamma_scale", _F),
        ("barrier_rate", _F),
        ("tangent_bias", _F),
        ("away_taper", _F),
        ("k_l", _F),
        ("k_o", _F),
        ("n_samples", _I),
        ("goal_u", _F, (3,)),
        ("goal_v", _F, (3,)),
    ],
    align=True,
)


def pack_params(
    config: ControllerConfig,
    goal_u=(0.0, 0.0, 0.0),
    goal_v=(0.0, 0.0, 0.0),
    radius_u: float = 0.0,
    radius_v: float = 0.0,
    height_v: float = 0.0,
) -> np.ndarray:
    """A one-element :data:`PARAMS` array for ``config``, the final goals and the vehicles' sizes."""
    c = config
    rec = records(1, PARAMS)
    r = rec[0]
    for name in PARAMS.names:
        if hasattr(c, name) and name not in ("cruise_u", "cruise_v"):
            r[name] = getattr(c, name)
    r["cruise_u"] = np.inf if c.cruise_u is None else c.cruise_u
    r["cruise_v"] = np.inf if c.cruise_v is None else c.cruise_v
    r["inflate_u"] = radius_u + c.buffer
    r["inflate_v"] = radius_v + c.buffer
    r["top_v"] = height_v + c.buffer
    r["printed_clearance"] = c.clearance == "printed"
    r["centroid_reference"] = c.reference == "centroid"
    r["softmin_blockage"] = c.blockage == "softmin"
    r["fixed_uav_goal"] = c.uav_goal == "independent"
    r["search"] = c.uav_goal == "search"
    r["predicted_phi"] = c.los_feedback == "predicted"
    r["goal_u"] = goal_u
    r["goal_v"] = goal_v
    return rec
