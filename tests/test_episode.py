"""Closed loop in MuJoCo through the task (issue 3's acceptance figures), both fidelities.

Marked slow; CI runs them. Collisions are counted twice — by MuJoCo contacts between a vehicle
and an obstacle at any physics substep, and by exact geometry on the swept steps.
"""

import numpy as np
import pytest

from mjlos.core.world import sample_world
from mjlos.experiments.study import RunOptions, run

pytestmark = pytest.mark.slow


def _study(fidelity, method, seeds):
    rows = []
    for s in seeds:
        m = run(sample_world("dense", s), RunOptions(method=method, fidelity=fidelity)).metrics
        m["seed"] = s
        rows.append(m)
        print(f"{fidelity} seed {s}: steps {m['steps']} reached {m['reached']} contacts {m['collisions_contact']} "
              f"exact {m['collisions']} LOS ray {m['los_fraction_ray']:.4f} {m['failure']}")  # fmt: skip
    return rows


@pytest.mark.parametrize("fidelity", ["kinematic", "dynamic"])
def test_proposed_dense_seeds_0_19(fidelity):
    """The forward mission (10 m ahead at 20 m) in MuJoCo: both goals on every seed, no contact
    with an obstacle at any substep, no exact collision, a median lead >= 9 m (0.9x), LOS by the
    ray >= 99.5 % of the steps and >= 97 % on every seed, a least hull clearance >= 0.3 m: issue
    15's bars, whatever the MuJoCo version. Measured (mujoco 4.1.0): 100 % on every seed in
    both fidelities, lead 10.1 m, least clearance 0.51 m kinematic, 0.55 m dynamic."""
    los_mean, los_min, clearance = 0.995, 0.97, 0.3
    rows = _study(fidelity, "proposed", range(20))
    failures = [f"seed {r['seed']}: {r['failure']}" for r in rows if r["failure"]]
    assert sum(r["collisions_contact"] for r in rows) == 0, failures
    assert sum(r["collisions"] for r in rows) == 0, failures
    assert all(r["reached"] for r in rows), failures
    assert not any(r["stalled"] for r in rows), failures
    los = np.array([r["los_fraction_ray"] for r in rows])
    assert los.mean() >= los_mean and los.min() >= los_min, los
    assert np.median([r["lead_m_median"] for r in rows]) >= 9.0
    assert min(min(r["min_clearance_m_uav"], r["min_clearance_m_ugv"]) for r in rows) >= clearance


def test_paper_mode_in_mujoco_collides():
    """Algorithm 1 as printed flies and drives into cylinders: MuJoCo's contacts report it."""
    rows = _study("kinematic", "paper", range(10))
    assert sum(r["collisions_contact"] > 0 for r in rows) >= 8
    assert all(r["collisions_contact"] > 0 or r["collisions"] == 0 for r in rows)
