"""LOS that holds in the physics (issue 15): the bars, on CI-sized studies.

MuJoCo's dynamic fidelity (the quadrotor's cascade, the differential-drive rover), dense and
sparse, the missions ``forward``, ``lead15``, ``fig7`` and ``fig8``, seeds 0-19 (the 100-seed
versions are ``mjlos run --fidelity dynamic --mission M --preset P --seeds 0-99``, in
docs/simulation.md). These are the issue's bars, not values measured on one MuJoCo version:
``.ci/run`` runs this module on the locked versions and again on the newest that resolve
(``pytest -m bars``).
"""

import numpy as np
import pytest

from mjlos.core.missions import get_mission
from mjlos.experiments.study import Job, RunOptions, run_jobs

pytestmark = [pytest.mark.slow, pytest.mark.bars]

SEEDS = range(20)
CASES = [(p, m) for p in ("dense", "sparse") for m in ("forward", "lead15", "fig7", "fig8")]


def _rows(preset: str, mission: str, fidelity: str) -> list[dict]:
    m = get_mission(mission)
    opts = RunOptions(fidelity=fidelity, config=m.config())
    return run_jobs([Job(preset, s, m, opts) for s in SEEDS], n_jobs=2)


@pytest.mark.parametrize(("preset", "mission"), CASES)
def test_dynamic_fidelity_keeps_the_link(preset, mission):
    """Ray LOS >= 99.5 % on average and >= 97 % on every seed; both goals on every seed, no
    contact, a least hull clearance >= 0.3 m; the median UAV lead >= 0.9x the target; the
    quadrotor's velocity tracking error at cruise, median <= 0.2 m/s."""
    rows = _rows(preset, mission, "dynamic")
    failures = [f"seed {r['seed']}: {r.get('failure') or r.get('error')}" for r in rows
                if r.get("failure") or r.get("error")]  # fmt: skip
    assert not failures, failures
    los = np.array([r["los_fraction_ray"] for r in rows])
    print(preset, mission, los.mean(), los.min())
    assert los.mean() >= 0.995 and los.min() >= 0.97, los
    assert all(r["reached"] for r in rows)
    assert sum(r["collisions_contact"] for r in rows) == 0
    assert min(min(r["min_clearance_m_uav"], r["min_clearance_m_ugv"]) for r in rows) >= 0.3
    target = get_mission(mission).lead
    assert np.median([r["lead_m_median"] for r in rows]) >= 0.9 * target
    assert np.median([r["tracking_error_m_s_uav"] for r in rows]) <= 0.2
    assert sum(r["bounds_relaxed_steps_accel"] for r in rows) == 0


@pytest.mark.parametrize("preset", ["dense", "sparse"])
def test_kinematic_fig8_keeps_the_link_on_every_seed(preset):
    """The Fig. 8 set-up in MuJoCo's kinematic fidelity: >= 97 % ray LOS on every seed."""
    rows = _rows(preset, "fig8", "kinematic")
    los = np.array([r["los_fraction_ray"] for r in rows])
    assert los.min() >= 0.97, los
    assert all(r["reached"] for r in rows) and sum(r["collisions_contact"] for r in rows) == 0
