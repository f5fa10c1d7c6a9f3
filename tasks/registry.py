"""The one registry of mjlos's tasks: the dm_control names, the Gymnasium ids and the PettingZoo
views all come from :data:`REGISTRY`, and so does the README's table (:func:`markdown_table`).

A single-link task is a preset × mission × scenario kind × fidelity (:class:`TaskEntry`); the
levels are three of them, named in the manner of safety-gymnasium:

| level | preset | mission | what else |
|---|---|---|---|
| ``level0`` | sparse | ``forward`` (10 m lead) | nothing: the easy case |
| ``level1`` | dense | ``lead15`` | a longer lead among more cylinders |
| ``level2`` | dense | ``fig8`` (the paper's Fig. 8) | a tower appears between them at 20 s; 0.1 m noise |

(In ``level2`` the positions are observed with Gaussian noise of 0.1 m per axis.)

Names: ``recon_<preset>_<fidelity>`` for a preset's own mission and the plain world (the four
original tasks keep their names), ``recon_<preset>_<mission>[_<kind>]_<fidelity>`` for the
rest, ``level<n>_<fidelity>``, and ``relay_canyon_<fidelity>``. The Gymnasium id of a task is
``mjlos/<name>-v0``.

What makes sense: sparse, dense and clutter fly ``forward``, ``lead15``, ``fig7`` and ``fig8``
in every scenario kind; the canyon flies its own ``lead30`` and the city its own ``forward``,
both plain (the canyon's walls leave no room for the kinds' towers; a city episode is 10 000
steps). ``overhead`` (lead 0) is a degenerate check, not a task.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

from mjlos.core.missions import get_mission, needs
from mjlos.core.scenarios import KINDS, NOISE_STD, noise_buffer, scenario, scenario_noise
from mjlos.core.world import World

__all__ = ["LEVELS", "REGISTRY", "TaskEntry", "entries", "markdown_table", "parallel_env"]

FIDELITIES = ("kinematic", "dynamic")
_MISSIONS = ("forward", "lead15", "fig7", "fig8")


@dataclass(frozen=True)
class TaskEntry:
    """One task: where (``preset``), what (``mission``), what goes wrong (``kind``, of
    :data:`mjlos.core.scenarios.KINDS`), how it is simulated (``fidelity``); a level's
    number, or the relay chain's ``relays`` (None for the single link)."""

    name: str
    preset: str
    mission: str
    kind: str
    fidelity: str
    level: int | None = None
    noise: float = 0.0  # std per axis of the observed positions [m]
    relays: int | None = None

    @property
    def gym_id(self) -> str | None:
        """``mjlos/<name>-v0``; the relay tasks are multi-agent (PettingZoo) only."""
        return None if self.relays is not None else f"mjlos/{self.name}-v0"

    @property
    def pettingzoo(self) -> bool:
        """Whether :func:`parallel_env` serves it: the relay tasks, and the plain worlds of a
        preset's own mission (the two-agent game, ``relays=0``; not the city's 10 000 steps)."""
        own = needs(self.preset).mission
        plain = self.kind == "plain" and self.mission == own and self.level is None
        return self.relays is not None or (plain and self.preset != "city")

    @property
    def max_steps(self) -> int:
        return needs(self.preset).max_steps

    def world(self, seed: int) -> World:
        """World ``seed`` of this task (the same seed, the same world)."""
        return scenario(self.kind, self.preset, seed, get_mission(self.mission))[0]

    def config(self):
        """The controller parameters of the mission and preset (the task's speed limits and
        the LOS parameters of its observation), the buffer widened for the noise (3σ)."""
        cfg = get_mission(self.mission).config(preset=self.preset)
        if self.noise:
            cfg = dataclasses.replace(cfg, buffer=cfg.buffer + noise_buffer(self.noise))
        return cfg

    def options(self) -> dict:
        """The :func:`mjlos.tasks.make_environment` keywords of this task."""
        return dict(
            config=self.config(),
            max_steps=self.max_steps,
            drive_scene=True,
            position_noise=self.noise,
        )


def _single(preset: str, mission: str, kind: str, fidelity: str) -> TaskEntry:
    own = mission == needs(preset).mission and kind == "plain"
    parts = [preset] + ([] if own else [mission] + ([] if kind == "plain" else [kind]))
    name = "recon_" + "_".join([*parts, fidelity])
    return TaskEntry(name, preset, mission, kind, fidelity, noise=scenario_noise(kind))


def _build() -> dict[str, TaskEntry]:
    out: list[TaskEntry] = []
    for fidelity in FIDELITIES:
        for preset in ("sparse", "dense", "clutter"):
            out += [_single(preset, m, k, fidelity) for m in _MISSIONS for k in KINDS]
        out += [_single("canyon", "lead30", "plain", fidelity)]
        out += [_single("city", "forward", "plain", fidelity)]
        out += [
            TaskEntry(f"level0_{fidelity}", "sparse", "forward", "plain", fidelity, level=0),
            TaskEntry(f"level1_{fidelity}", "dense", "lead15", "plain", fidelity, level=1),
            TaskEntry(
                f"level2_{fidelity}",
                "dense",
                "fig8",
                "sudden_occluder",
                fidelity,
                level=2,
                noise=NOISE_STD,
            ),
            TaskEntry(f"relay_canyon_{fidelity}", "canyon", "lead30", "plain", fidelity, relays=1),
        ]
    return {e.name: e for e in out}


REGISTRY: dict[str, TaskEntry] = _build()
LEVELS = tuple(e for e in REGISTRY.values() if e.level is not None)


def entries(**where) -> tuple[TaskEntry, ...]:
    """The entries whose fields equal ``where`` (``entries(preset="dense", kind="noisy")``)."""
    return tuple(e for e in REGISTRY.values() if all(getattr(e, k) == v for k, v in where.items()))


def parallel_env(name: str, **options):
    """Entry ``name`` as a PettingZoo ``ParallelEnv``
    (:class:`~mjlos.tasks.multiagent.ChainParallelEnv`, the ``[multiagent]`` extra): the rover
    and the scout (and the relays of a relay task) as agents; ``options`` go to it."""
    from mjlos.errors import InputError

    e = REGISTRY.get(name)
    if e is None or not e.pettingzoo:
        served = ", ".join(n for n, x in REGISTRY.items() if x.pettingzoo)
        raise InputError(f"task: {name!r} has no PettingZoo view; these have: {served}")
    from mjlos.tasks.multiagent import ChainParallelEnv

    options.setdefault("relays", e.relays or 0)
    return ChainParallelEnv(fidelity=e.fidelity, preset=e.preset, **options)


@functools.cache
def markdown_table() -> str:
    """The README's table of tasks, from :data:`REGISTRY` (a test keeps the README equal to it)."""
    rows = [
        "| tasks | preset | missions | scenario kinds | fidelities | views |",
        "|---|---|---|---|---|---|",
    ]

    def views(es) -> str:
        v = ["dm_control"] + (["Gymnasium"] if any(e.gym_id for e in es) else [])
        return ", ".join(v + (["PettingZoo"] if any(e.pettingzoo for e in es) else []))

    groups: dict[tuple, list[TaskEntry]] = {}
    for e in REGISTRY.values():
        key = ("level" if e.level is not None else "relay" if e.relays else "recon", e.preset)
        groups.setdefault(key, []).append(e)
    for (what, preset), es in groups.items():
        if what == "level":
            continue
        pattern = {
            "relay": "`relay_canyon_<fidelity>`",
            "recon": f"`recon_{preset}_<fidelity>`"
            + (f", `recon_{preset}_<mission>[_<kind>]_<fidelity>`" if len(es) > 2 else ""),
        }[what]
        rows.append(
            f"| {len(es)}: {pattern} | {preset} | "
            f"{', '.join(dict.fromkeys(e.mission for e in es))} | "
            f"{', '.join(dict.fromkeys(e.kind for e in es))} | "
            f"{', '.join(dict.fromkeys(e.fidelity for e in es))} | {views(es)} |"
        )
    rows += ["", "| level | tasks | preset | mission | scenario kind | position noise |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for n in sorted({e.level for e in LEVELS}):
        es = [e for e in LEVELS if e.level == n]
        e = es[0]
        rows.append(
            f"| {n} | {', '.join(f'`{x.name}`' for x in es)} | {e.preset} | {e.mission} | "
            f"{e.kind} | {e.noise:g} m |"
        )
    return "\n".join(rows) + "\n"
