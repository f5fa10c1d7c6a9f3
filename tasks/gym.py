"""A Gymnasium view of the mjlos tasks, through Farama's dm_control converter (``shimmy``).

Importing this module registers one id per task, ``mjlos/<task name>-v0``::

    import gymnasium, mjlos.tasks.gym
    env = gymnasium.make("mjlos/recon_dense_kinematic-v0", seed=3)

Observations are a ``gymnasium.spaces.Dict`` of the task's named arrays; actions the same
``[v_u (3), v_v (2)]`` box. Keyword arguments reach :func:`mjlos.tasks.load`.
"""

from __future__ import annotations

import gymnasium
from mjlos.tasks import ALL_TASKS, load
from shimmy import DmControlCompatibilityV0

__all__ = ["GYM_IDS", "make"]


def make(
    name: str, seed: int | None = None, render_mode: str | None = None, **overrides
) -> gymnasium.Env:
    """The named task as a Gymnasium environment (``render_mode`` ``"rgb_array"`` renders offscreen)."""
    return DmControlCompatibilityV0(load(name, seed=seed, **overrides), render_mode=render_mode)


GYM_IDS = tuple(f"mjlos/{name}-v0" for name in ALL_TASKS)

for _name, _id in zip(ALL_TASKS, GYM_IDS):
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point="mjlos.tasks.gym:make", kwargs={"name": _name})
