"""What one controller step reports, and the checks on what it is given (a leaf module).

:data:`DIAGNOSTICS` is the structured dtype the compiled step writes into; :class:`Diagnostics`
is a read-only view of one record with a property per field; a whole episode's records form a
structured array of the same dtype. :func:`check_positions` raises the
:class:`~mjlos.errors.InputError` for positions the step refuses, from the status code it returns.
"""

from __future__ import annotations

import numpy as np

from mjlos.errors import InputError

__all__ = [
    "DIAGNOSTICS",
    "FIELD_DOCS",
    "STATUS",
    "Diagnostics",
    "check_positions",
    "raise_for_status",
    "vector3",
]

_F, _B, _I = np.float64, np.bool_, np.int64

# (name, dtype, shape, meaning): the one place the layout is written down, one row a field.
# fmt: off
_FIELDS = (
    ("v_u", _F, (3,), "UAV velocity command [m/s], eq. 30 then M^obs and saturation"),
    ("v_v", _F, (3,), "UGV velocity command [m/s]; z is 0"),
    ("f_u", _F, (3,), "UAV field before modulation [m/s], eqs. 1, 4-7, 28 and the d_d term"),
    ("f_v", _F, (3,), "UGV field before modulation [m/s], eq. 1 braked by eq. 29"),
    ("goal_u", _F, (3,), "the UAV goal used this step [m]"),
    ("phi_los", _F, (), "Φ_LOS, eq. 22"),
    ("phi_bar", _F, (), "Φ̄ = Φ/(1+Φ), eq. 36"),
    ("delta_los_min", _F, (), "Δ_LOS^min [m], eq. 23"),
    ("sigma_blk", _F, (), "blockage indicator σ_blk [m], eq. 24 / spec §7.9"),
    ("d_min_u", _F, (), "UAV agent clearance d_u^min [m], eq. 19"),
    ("d_min_v", _F, (), "UGV agent clearance d_v^min [m], eq. 19"),
    ("rho", _F, (), "UGV brake ρ = tanh(κ σ_blk), eq. 29 (0 once it timed out, spec §7.6)"),
    ("leash", _F, (), "share of its field the leash leaves the rover while the UAV lags, spec §7.7"),
    ("sigma_f", _F, (), "ahead hinge σ_f [m], eq. 5"),
    ("lead", _F, (), "UAV lead along the rover's direction of travel ĥ·P(x_u − x_v) [m], spec §7.4"),
    ("e_d", _F, (), "distance error ‖x_u − x_v‖ − d_d [m], eq. 42"),
    ("lyapunov", _F, (), "Lyapunov V, eq. 43"),
    ("eig_u", _F, (3,), "(λ_u1, λ_u2, λ_u3), eq. 38"),
    ("eig_v", _F, (3,), "(λ_v1, λ_v2, λ_v3 = 1), eq. 38"),
    ("basis_u", _F, (3, 3), "E_u, columns e_u1 e_u2 e_u3, eqs. 32-33"),
    ("basis_v", _F, (3, 3), "E_v, columns e_v1 e_v2 ẑ"),
    ("m_u", _F, (3, 3), "M_u = E_u Λ_u E_uᵀ, eq. 31"),
    ("m_v", _F, (3, 3), "M_v, eq. 31"),
    ("fallback_u", _B, (), "UAV basis in its fallback branch, eq. 33"),
    ("fallback_v", _B, (), "UGV basis in its fallback branch"),
    ("viewpoint", _F, (3,), "the chosen spot: lead a, lateral b, altitude z [m], spec §7.5"),
    ("vp_feasible", _B, (), "the chosen spot keeps LOS by the margin, now and ahead"),
    ("vp_clearance", _F, (), "horizontal clearance of the chosen spot's link [m]"),
    ("vp_candidates", _I, (), "how many candidate spots the search examined"),
    ("blocked_time", _F, (), "how long the link has been blocked in a row [s]"),
    ("tracking_error", _F, (),
     "the UAV's measured tracking error beyond the response model, filtered [m/s], spec §7.8"),
    ("link_margin", _F, (),
     "the clearance the search asks of a link: los_margin + track_margin × tracking_error [m]"),
    ("command_relaxed", _I, (),
     "0: the UAV command kept its jerk and acceleration bounds; 1: "
     "the jerk bound, 2: the acceleration bound too, gave way to the barrier, spec §7.8"),
    ("compute_time", _F, (), "controller compute time [s]"),
    ("status", _I, (), "0, or why the step refused its input (see STATUS)"),
)
# fmt: on
DIAGNOSTICS = np.dtype([(name, t, shape) for name, t, shape, _ in _FIELDS], align=True)
FIELD_DOCS = {name: doc for name, _, _, doc in _FIELDS}

STATUS = {
    0: "ok",
    1: "positions must be finite",
    2: "UAV and UGV at the same point: the LOS segment is undefined",
    3: "the step's result is not finite (positions too large?)",
    4: "two neighbouring nodes of the relay chain at one point: a link is undefined",
    5: "a position lies beyond ±1e7 m (ten times the largest workspace)",
}


def _field(name: str):
    def get(self):
        v = self._r[name]
        return v.copy() if isinstance(v, np.ndarray) else v.item()

    return property(get, doc=FIELD_DOCS[name])


class Diagnostics:
    """Read-only view of one step's :data:`DIAGNOSTICS` record (its own copy)."""

    __slots__ = ("_r",)

    def __init__(self, record):
        self._r = record

    def record(self) -> np.void:
        """A copy of the underlying record."""
        return self._r.copy()

    def store(self, records: np.ndarray, k: int) -> None:
        """Copy this record into ``records[k]`` (a :data:`DIAGNOSTICS` array), without the
        intermediate copy :meth:`record` makes."""
        records[k] = self._r

    def __repr__(self) -> str:
        return (
            f"Diagnostics(phi_bar={self.phi_bar:.4f}, sigma_blk={self.sigma_blk:.4f}, "
            f"lead={self.lead:.2f}, e_d={self.e_d:.3f})"
        )


for _name in DIAGNOSTICS.names:
    setattr(Diagnostics, _name, _field(_name))


def vector3(x, name: str) -> np.ndarray:
    """``x`` as a new float array of 3 finite numbers, or :class:`InputError` naming ``name``."""
    try:
        a = np.array(x, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{name}: expected 3 finite numbers, got {x!r}") from None
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"{name}: expected 3 finite numbers, got {a.tolist()}")
    return a


def check_positions(x_u, x_v) -> tuple[np.ndarray, np.ndarray]:
    """``x_u, x_v`` as float arrays of shape (3,), or :class:`InputError` naming the bad one."""
    out = []
    for name, x in (("x_u", x_u), ("x_v", x_v)):
        try:
            a = np.asarray(x, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise InputError(f"{name}: expected 3 finite numbers, got {x!r}") from None
        if a.shape != (3,):
            raise InputError(f"{name}: expected shape (3,), got {a.shape}")
        out.append(a)
    return out[0], out[1]


def raise_for_status(status: int, x_u, x_v) -> None:
    """The :class:`InputError` for a nonzero status of the compiled step."""
    if not status:
        return
    if status == 1:
        for name, x in (("x_u", x_u), ("x_v", x_v)):
            a = np.asarray(x, dtype=float)
            if not np.all(np.isfinite(a)):
                raise InputError(f"{name}: must be finite, got {a.tolist()}")
    raise InputError(
        f"x_u, x_v: {STATUS.get(status, f'status {status}')} "
        f"(x_u = {np.asarray(x_u).tolist()}, x_v = {np.asarray(x_v).tolist()})"
    )
