"""The method registry: one name per policy the tools, studies and comparisons can run.

``METHODS[name]`` is a :class:`Method`; ``make_policy(name, world, config)`` builds its policy for
a world. Every method starts from the same :class:`~mjlos.core.config.ControllerConfig` (the mission:
speeds, control period, lead, altitude) and may change it (``Method.configure``); variants are
registered with :func:`register`, not copied.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass

from mjlos.core.config import NAVIGATION_OFF, PAPER_OVERRIDES, ControllerConfig
from mjlos.core.controller import Controller
from mjlos.errors import InputError

__all__ = ["ABLATIONS", "METHODS", "Method", "make_policy", "method_config", "register"]


@dataclass(frozen=True)
class Method:
    """A registered method: how it changes the shared config, and how it builds a policy."""

    name: str
    description: str
    overrides: dict = dataclasses.field(default_factory=dict)  # applied to the shared config
    build: Callable | None = None  # (world, config, radius_u, radius_v) -> policy; None: Controller
    chain: object | None = None  # a ChainConfig: a relay chain's method (spec §9), run by run_chain

    def configure(self, config: ControllerConfig | None = None) -> ControllerConfig:
        """The config this method runs with."""
        base = config if config is not None else ControllerConfig()
        return dataclasses.replace(base, **self.overrides) if self.overrides else base

    def make(
        self,
        world,
        config: ControllerConfig | None = None,
        radius_u=0.0,
        radius_v=0.0,
        height_v=0.0,
    ):
        """The policy for ``world``; the vehicles' sizes as in :class:`~mjlos.core.controller.Controller`."""
        cfg = self.configure(config)
        if self.chain is not None:
            from mjlos.core.chain import ChainController

            return ChainController.from_world(
                world, cfg, self.chain, radius_u=radius_u, radius_v=radius_v, height_v=height_v
            )
        if self.build is None:
            return Controller.from_world(
                world, cfg, radius_u=radius_u, radius_v=radius_v, height_v=height_v
            )
        return self.build(world, cfg, radius_u, radius_v)


METHODS: dict[str, Method] = {}


def register(method: Method) -> Method:
    if method.name in METHODS:
        raise ValueError(f"method {method.name!r} is already registered")
    METHODS[method.name] = method
    return method


def _get(name: str) -> Method:
    if name not in METHODS:
        raise InputError(f"method: expected one of {', '.join(METHODS)}, got {name!r}")
    return METHODS[name]


def method_config(name: str, config: ControllerConfig | None = None) -> ControllerConfig:
    """The config method ``name`` runs with, from the shared ``config``."""
    return _get(name).configure(config)


def make_policy(name: str, world, config: ControllerConfig | None = None, **kwargs):
    """Method ``name``'s policy for ``world`` (``reset()``, ``step(x_u, x_v)``)."""
    return _get(name).make(world, config, **kwargs)


register(Method("proposed", "the modulation controller with the spec §7 additions (default)"))
register(
    Method(
        "paper",
        "Algorithm 1 as printed: fixed goals, printed clearance, eq. 24 blockage, no avoidance",
        overrides=PAPER_OVERRIDES,
    )
)

# Ablations of the proposed method (issue 11): each removes one part, everything else as `proposed`.
ABLATIONS = (
    ("no_los_mod", "ablation: no LOS modulation (M^LOS = I; the obstacle modulation only)",
     dict(los_modulation=False)),
    ("no_recovery", "ablation: no blockage recovery (a blocked link ignored: no brake, no "
     "recovery search)", dict(recovery=False)),
    ("no_dd", "ablation: no distance-setpoint term (k_d = 0, as Algorithm 1 prints it)",
     dict(k_d=0.0)),
    ("softmin_blockage", "ablation: the paper's soft-min blockage indicator (eq. 24) instead of "
     "the exact segment test", dict(blockage="softmin")),
    ("eq35", "ablation: eq. 35 anchor eigenvalues (alpha, beta, gamma of ControllerConfig) "
     "instead of the Table 2 designs", dict(eigen_design="eq35")),
    ("no_search", "ablation: no viewpoint search (the UAV's goal is the spot straight ahead at the "
     "lead, the baselines' target)", dict(uav_goal="ahead")),
    ("no_route", "ablation: no rover route (the rover heads straight for its goal, as the "
     "baselines do; the obstacle modulation still turns it)", dict(route=False)),
    ("no_barrier", "ablation: no barrier on the commands (spec §7.8: a step may close any share "
     "of a gap)", dict(barrier_rate=0.0)),
)  # fmt: skip
for _name, _doc, _overrides in ABLATIONS:
    register(Method(_name, _doc, overrides=_overrides))

# The classical baselines of Section 3.4 and CBF-LOS (mjlos.baselines builds on the core above),
# then each with the proposed method's rover route, barrier and UAV detour (issue 21: equal
# scaffolding, mjlos.baselines.nav), and the proposed method without them.
from mjlos.baselines.apf import APF, APFNav  # noqa: E402
from mjlos.baselines.cbf import CBF, CBFNav  # noqa: E402
from mjlos.baselines.dwa import DWA, DWANav  # noqa: E402
from mjlos.baselines.vo import VO, VONav  # noqa: E402


def _from_world(cls, world, config, radius_u: float = 0.0, radius_v: float = 0.0):
    """A baseline policy of class ``cls`` for ``world`` (a :attr:`Method.build`)."""
    return cls.from_world(world, config, radius_u=radius_u, radius_v=radius_v)


BASELINES = (
    ("apf", "APF-LOS: attraction, repulsion in ρ0, LOS deadband", APF, APFNav),
    ("dwa", "DWA-LOS: dynamic window, rollouts, LOS cost", DWA, DWANav),
    ("vo", "VO-LOS: 64 velocities, H-step rejection, LOS score", VO, VONav),
    ("cbf", "CBF-LOS: one QP per step, barriers on obstacles and the link", CBF, CBFNav),
)
for _name, _doc, _bare, _ in BASELINES:
    register(Method(_name, _doc, build=functools.partial(_from_world, _bare)))
for _name, _doc, _, _nav in BASELINES:
    register(Method(f"{_name}_nav", f"{_doc}; with the proposed method's rover route, barrier "
                    "and UAV detour", build=functools.partial(_from_world, _nav)))  # fmt: skip
register(
    Method(
        "proposed_bare",
        "proposed without its navigation stack (no rover route, barrier or UAV detour), as the "
        "baselines run",
        overrides=NAVIGATION_OFF,
    )
)
register(
    Method(
        "proposed_pred",
        "proposed, its eigenvalues following Φ̄_pred of its command (Section 3.4)",
        overrides={"los_feedback": "predicted"},
    )
)

# The relay chain (spec §9, issue 19): one relay between the rover and the scout, placed by the
# chain's search or by a baseline's rule; everything else shared.
from mjlos.core.chain import ChainConfig  # noqa: E402

for _name, _placement, _doc in (
    ("chain", "search", "relay chain, K = 1: the placement search scoring both links (spec §9)"),
    ("chain_midpoint", "midpoint", "relay chain baseline: the relay at the rover-scout midpoint, "
     "at the ceiling"),
    ("chain_graph", "graph", "relay chain baseline: the visibility graph's widest path, "
     "recomputed every step"),
    ("chain_connectivity", "connectivity", "relay chain baseline: the relay up the gradient of "
     "log λ₂ (after Realm)"),
):  # fmt: skip
    register(Method(_name, _doc, chain=ChainConfig(relays=1, placement=_placement)))
