"""The controller's parameters as the compiled code reads them: one typed record.

:data:`PARAMS` is a numpy structured dtype generated from :class:`~mjlos.core.config.ControllerConfig`'s
declarations (:func:`mjlos.core.declare.record_dtype`: the compiled fields in declaration order,
choices as flags, an unset cruise speed as ``inf``), followed by :data:`DERIVED`, the fields that
are no setting. :func:`pack_params` fills a one-element array of it. Compiled functions take the
record (``p = params[0]``) and read fields by name (``p.kappa``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mjlos.core.config import ControllerConfig
from mjlos.core.declare import parameter_table, record_dtype, write_record
from mjlos.core.jit import records

__all__ = ["DERIVED", "PARAMS", "Derived", "pack_params", "parameters_page"]

_F = np.float64


class Derived(NamedTuple):
    """A field of the record that is no setting: a float64 (or ``shape`` of them)."""

    name: str
    doc: str
    shape: tuple = ()


# The record's fields that are not settings, each computed once, in :func:`_derived`.
DERIVED = (
    Derived("inflate_u", "UAV: cylinders grow by its radius + buffer for avoidance [m]"),
    Derived("inflate_v", "rover: cylinders grow by its footprint radius + buffer [m]"),
    Derived("top_v", "rover: it avoids cylinders based below its height + buffer [m]"),
    # read with a fixed UAV goal and by the baselines; a moving goal's setpoint is its distance
    Derived("d_d", "distance setpoint hypot(lead, altitude) [m], spec §7.2, 7.4"),
    Derived("goal_u", "final UAV goal [m]", (3,)),
    Derived("goal_v", "final UGV goal [m]", (3,)),
)

PARAMS = record_dtype(ControllerConfig, [(d.name, _F, d.shape) for d in DERIVED])


def _derived(c: ControllerConfig, goal_u, goal_v, radius_u, radius_v, height_v) -> dict:
    """The :data:`DERIVED` fields' values."""
    return {
        "inflate_u": radius_u + c.buffer,
        "inflate_v": radius_v + c.buffer,
        "top_v": height_v + c.buffer,
        "d_d": c.d_d,
        "goal_u": goal_u,
        "goal_v": goal_v,
    }


def pack_params(
    config: ControllerConfig,
    goal_u=(0.0, 0.0, 0.0),
    goal_v=(0.0, 0.0, 0.0),
    radius_u: float = 0.0,
    radius_v: float = 0.0,
    height_v: float = 0.0,
) -> np.ndarray:
    """A one-element :data:`PARAMS` array for ``config``, the final goals (3,) [m] and the
    vehicles' sizes [m]."""
    rec = records(1, PARAMS)
    r = rec[0]
    write_record(r, config)
    values = _derived(config, goal_u, goal_v, radius_u, radius_v, height_v)
    if values.keys() != {d.name for d in DERIVED}:  # each derived field filled, none invented
        raise AssertionError(f"PARAMS: derived {sorted(values)}, declared {DERIVED}")
    for name, v in values.items():
        r[name] = v
    return rec


def parameters_page(others: tuple = ()) -> str:
    """``docs/parameters.md``: every :class:`ControllerConfig` field as declared, the record's
    derived fields, then a table per config class of ``others`` (the baselines': the layer above
    passes them; ``mjlos params --write docs/parameters.md`` regenerates the page)."""
    derived = "\n".join(f"| `{d.name}` | {d.doc} |" for d in DERIVED)
    tables = "".join(
        f"\n## `{c.__name__}` (`{c.__module__}`)\n\n{parameter_table(c)}" for c in others
    )
    return f"""# Parameters

Generated from the declarations in `mjlos/core/config.py` by
`mjlos params --write docs/parameters.md`; do not edit by hand (a test checks it is up to date).
Each field of `ControllerConfig` is declared once, with its default, unit, range, source and
group; its validation, its place in the compiled record (`mjlos.core.params.PARAMS`) and this
table are generated from that declaration. *record*: how the field reaches the compiled code
(as is, as boolean flags, or not at all: read in Python where named).

{parameter_table(ControllerConfig)}
The record also holds fields that are no setting, computed in `mjlos.core.params.pack_params`:

| field | meaning |
|---|---|
{derived}
{tables}"""
