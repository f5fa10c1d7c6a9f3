"""The 1 km city (issue 17, docs/scale.md): the README's claims on CI-sized studies.

The 20-seed versions are ``mjlos run --preset city --seeds 0-19`` (MuJoCo kinematic) and
``... --fidelity rollout``; their figures are in docs/scale.md.
"""

import numpy as np
import pytest

from mjlos.core.missions import get_mission, needs
from mjlos.experiments.study import Job, RunOptions, run_jobs

pytestmark = pytest.mark.slow


def _rows(fidelity: str, seeds) -> list[dict]:
    m = get_mission("forward")
    opts = RunOptions(fidelity=fidelity, config=m.config(preset="city"),
                      max_steps=needs("city").max_steps)  # fmt: skip
    assert opts.config.local_range == 60.0  # the preset's step visits the towers nearby
    return run_jobs([Job("city", s, m, opts) for s in seeds], n_jobs=2)


@pytest.mark.parametrize(("fidelity", "seeds"), [("rollout", range(10)), ("kinematic", range(2))])
def test_the_city_reaches_its_goals_and_keeps_the_link(fidelity, seeds):
    rows = _rows(fidelity, seeds)
    failures = [f"seed {r['seed']}: {r.get('failure') or r.get('error')}" for r in rows
                if r.get("failure") or r.get("error")]  # fmt: skip
    assert not failures, failures
    assert all(r["reached"] for r in rows) and sum(r["collisions"] for r in rows) == 0
    los = np.array([r["los_fraction_exact"] for r in rows])
    assert los.mean() >= 0.995 and los.min() >= 0.97, los
    if fidelity == "kinematic":
        assert min(r["los_fraction_ray"] for r in rows) >= 0.97
        assert sum(r["collisions_contact"] for r in rows) == 0
    assert np.median([r["lead_m_median"] for r in rows]) >= 0.9 * get_mission("forward").lead
