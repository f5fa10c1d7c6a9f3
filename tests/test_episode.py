"""Closed loop in MuJoCo through the task (issue 3's acceptance figures), both fidelities.

Marked slow; CI runs them. Collisions are counted twice — by MuJoCo contacts between a vehicle
and an obstacle at any physics substep, and by exact geometry on the swept steps.
"""

import numpy as np
import pytest
from mjlos.tasks import make_environment
from mjlos.tasks.episode import ControllerPolicy, run_episode

from mjlos.config import ControllerConfig
from mjlos.controller import Controller
from mjlos.world import sample_world

pytestmark = pytest.mark.slow


def _study(fidelity, config, seeds):
    rows = []
    for s in seeds:
        w = sample_world("dense", s)
        env = make_environment(w, fidelity, config)
        m = run_episode(env, ControllerPolicy(Controller.from_world(w, config))).metrics
        m["seed"] = s
        rows.append(m)
        print(f"{fidelity} seed {s}: steps {m['steps']} reached {m['reached']} contacts {m['collisions_contact']} "
              f"exact {m['collisions']} LOS ray {m['los_fraction_ray']:.4f} {m['failure']}")  # fmt: skip
    return rows


@pytest.mark.parametrize("fidelity", ["kinematic", "dynamic"])
def test_proposed_dense_seeds_0_19(fidelity):
    rows = _study(fidelity, ControllerConfig(), range(20))
    failures = [f"seed {r['seed']}: {r['failure']}" for r in rows if r["failure"]]
    assert sum(r["collisions_contact"] for r in rows) == 0, failures
    assert sum(r["collisions"] for r in rows) == 0, failures
    assert sum(r["reached"] for r in rows) >= 19, failures
    assert np.mean([r["los_fraction_ray"] for r in rows]) >= 0.99


def test_paper_mode_in_mujoco_collides():
    """Algorithm 1 as printed flies and drives into cylinders: MuJoCo's contacts report it."""
    rows = _study("kinematic", ControllerConfig.paper(), range(10))
    assert sum(r["collisions_contact"] > 0 for r in rows) >= 8
    assert all(r["collisions_contact"] > 0 or r["collisions"] == 0 for r in rows)
