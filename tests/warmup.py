"""numba's compile, shared between pytest-xdist's workers instead of repeated in each.

With an empty numba cache every worker compiles each function its tests call: about 140 s of
compile on a 2-core machine, the same functions in both workers at once. Here, before its
tests, each of the first two workers runs one of :data:`SHARES` (jobs of a few steps through
groups of entry points), which writes their machine code to numba's on-disk cache. xdist starts
no test before every worker has collected, so by then each worker loads the other shares from
the cache. The cached code is the same machine code the worker would have compiled: no result
changes. With a warm cache the jobs only load it (a few seconds).

Only with ``MJLOS_TEST_WARMUP=1`` (``.ci/run`` sets it for the whole suite): a few test files
run on two workers after an edit (which empties the cache, keyed on the sources) would otherwise
wait for every function to compile, not only the ones they call. A single process (no xdist)
never runs the jobs.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

# a world drawn by hand (one tower), so that the jobs that do not sample compile nothing of it
from mjlos.viz.demo import blocking_world as _world


def _controller() -> None:
    from mjlos.experiments.episode import rollout

    rollout(_world(), max_steps=5)


def _tasks() -> None:
    from mjlos.tasks import make_environment

    for fidelity in ("kinematic", "dynamic"):
        env = make_environment(_world(), fidelity, max_steps=3)
        env.reset()
        env.step(np.zeros(5))


def _sampler() -> None:
    from mjlos.core.world import sample_world

    for preset in ("dense", "sparse", "clutter"):
        sample_world(preset, 0)


def _baselines(*names: str):
    def job() -> None:
        from mjlos.experiments.episode import rollout
        from mjlos.experiments.methods import make_policy

        w = _world()
        for name in names:
            rollout(w, policy=make_policy(name, w), max_steps=3)

    return job


def _chain() -> None:
    from mjlos.experiments.relays import run_chain

    run_chain(_world(), relays=1, fidelity="rollout", max_steps=3)


# The two shares, each in the order its jobs build on one another (the chain on the
# controller's functions, the second baselines on the first's LOS ones). With an empty cache
# on the 2-core CI machine (2026-12-24) each took 85-115 s with the other running beside it.
SHARES = (
    (("controller", _controller), ("chain", _chain), ("tasks", _tasks)),
    (("apf, dwa", _baselines("apf", "dwa", "apf_nav", "dwa_nav")),
     ("vo, cbf", _baselines("vo", "cbf", "vo_nav", "cbf_nav")), ("sampler", _sampler)),
)  # fmt: skip


def share(worker: int) -> tuple:
    """The ``(name, job)`` pairs worker number ``worker`` runs (none beyond the second)."""
    return SHARES[worker] if worker < len(SHARES) else ()


def run_share() -> None:
    """In an xdist worker (``PYTEST_XDIST_WORKER``: ``gw<i>``), run that worker's share."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    if workers < 2 or not worker.startswith("gw") or os.environ.get("MJLOS_TEST_WARMUP") != "1":
        return
    from mjlos.core.jit import JIT_DISABLED

    if JIT_DISABLED:
        return
    t0 = time.perf_counter()
    jobs = share(int(worker[2:]))
    for _, job in jobs:
        job()
    names = ", ".join(name for name, _ in jobs)
    print(f"[{worker}] numba warm-up ({names}): {time.perf_counter() - t0:.1f} s", file=sys.stderr)
