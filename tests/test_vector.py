"""WorkerVectorEnv (issue 20): the SyncVectorEnv's semantics over worker processes."""

import os
import signal
import threading
import time

import gymnasium
import numpy as np
import pytest

from mjlos.errors import InputError
from mjlos.tasks.vector import BatchedSyncVectorEnv, WorkerVectorEnv, make_vector


def _same(a, b) -> bool:
    """The same keys in the same order, values and dtypes."""
    if isinstance(a, dict):
        return list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and np.array_equal(a, b)


@pytest.mark.parametrize(
    ("flatten", "local", "context"),
    [(True, True, None), (False, True, None), (True, False, None), (True, True, "forkserver")],
)
def test_worker_vector_env_steps_like_the_sync_one(flatten, local, context):
    """Five copies in two shares (3 + 2: this process and a worker, or two workers) against
    SyncVectorEnv, through two episode ends: observations, rewards, ends and every info key,
    step for step; with workers forked (Linux's default before Python 3.14) or started by a
    fork server (its default since), whose shared memory and semaphores are passed to them."""
    from functools import partial

    from gymnasium.vector import SyncVectorEnv

    from mjlos.tasks.gym import make

    kw = dict(normalize_actions=True, flatten=flatten, max_steps=40)
    fns = [partial(make, "level0_kinematic", seed=i, **kw) for i in range(5)]
    a = SyncVectorEnv(fns)  # Gymnasium's own, the reference
    b = WorkerVectorEnv(fns, workers=2, local=local, context=context)
    c = make_vector("level0_kinematic", 5, workers=1, seed=0, **kw)  # BatchedSyncVectorEnv
    assert isinstance(b, WorkerVectorEnv) and sorted(b._sizes) == [2, 3]
    assert isinstance(c, BatchedSyncVectorEnv)
    try:
        assert b.observation_space == a.observation_space == c.observation_space
        assert b.action_space == a.action_space == c.action_space
        ra, rb, rc = a.reset(seed=3), b.reset(seed=3), c.reset(seed=3)
        assert _same(ra[0], rb[0]) and _same(ra[1], rb[1])
        assert _same(ra[0], rc[0]) and _same(ra[1], rc[1])
        assert list(rb[1]["world_seed"]) == [3, 4, 5, 6, 7]  # env i plays world seed + i
        rng = np.random.default_rng(0)
        ended = 0
        for _ in range(90):
            act = rng.uniform(-1, 1, (5, 5))
            ra, rb, rc = a.step(act), b.step(act), c.step(act)
            for x, y, z in zip(ra, rb, rc):
                assert _same(x, y) and _same(x, z)
            ended += int(ra[3].sum())
        assert ended >= 5  # every copy reached its step limit at least once
        assert c._packing  # the mjlos environments' packed steps ran
    finally:
        a.close()
        b.close()
        c.close()
    with pytest.raises(InputError, match="closed"):
        b.step(np.zeros((5, 5)))


def test_bad_arguments_and_worker_errors_are_clear():
    with pytest.raises(InputError, match="workers"):
        make_vector("level0_kinematic", 2, workers=3)
    with pytest.raises(InputError, match="num_envs"):
        make_vector("level0_kinematic", 0)
    env = make_vector("level0_kinematic", 2, workers=2, normalize_actions=True)
    try:
        env.reset(seed=0)
        bad = np.zeros((2, 5))
        bad[1, 2] = np.nan
        with pytest.raises(InputError, match=r"action\[2\]"):  # raised in a worker, named here
            env.step(bad)
    finally:
        env.close()


def _add_info_and_ours(infos: list[dict]) -> dict:
    """``_batched_infos(infos)``, asserted equal to ``VectorEnv._add_info`` applied environment
    by environment: the keys and their order, each array's dtype, shape and values."""
    from types import SimpleNamespace

    from gymnasium.vector import VectorEnv

    from mjlos.tasks.vector import _batched_infos

    want, env = {}, SimpleNamespace(num_envs=len(infos))
    for i, info in enumerate(infos):
        want = VectorEnv._add_info(env, want, info, i)
    got = _batched_infos(infos, len(infos))
    assert list(got) == list(want)
    for k in want:
        assert got[k].dtype == want[k].dtype and got[k].shape == want[k].shape, k
        if got[k].dtype == object:
            assert list(got[k]) == list(want[k]), k
        else:
            assert np.array_equal(got[k], want[k], equal_nan=got[k].dtype.kind == "f"), k
    return got


def test_batched_infos_are_gymnasiums_add_info():
    """Values of every type (the array typed by the first value), keys some environments lack,
    the masks and the key order; a dict value is left to ``_add_info`` (None)."""
    from mjlos.tasks.vector import _batched_infos

    _add_info_and_ours([
        {"a": 1.5, "b": 3, "c": True, "arr": np.arange(3.0), "obj": "x"},
        {"b": 4, "d": np.float32(2.0), "a": 2.5},
        {},
        {"c": False, "arr": np.ones(3), "obj": None, "d": 7},
    ])  # fmt: skip
    assert _batched_infos([{"nested": {"x": 1}}], 1) is None


def test_the_one_call_merge_is_add_info_too():
    """Every environment with every key (the merge's one-call path): scalars of one type, a
    column whose types differ (a float then an int and None: filled value by value), arrays,
    numpy scalars and objects; a dict or a ``final_obs`` is left to ``_add_info``."""
    from mjlos.tasks.vector import _batched_infos

    got = _add_info_and_ours([
        {"f": 0.5, "mixed": 1.5, "i": 2, "b": True, "arr": np.arange(3.0), "f32": np.float32(1),
         "nb": np.bool_(True), "obj": "x", "none": None},
        {"f": 1.5, "mixed": 2, "i": 3, "b": False, "arr": np.ones(3), "f32": np.float32(2),
         "nb": np.bool_(False), "obj": "y", "none": None},
        {"f": 2.5, "mixed": None, "i": -1, "b": True, "arr": np.zeros(3), "f32": np.float32(3),
         "nb": np.bool_(True), "obj": 7, "none": None},
    ])  # fmt: skip
    assert np.isnan(got["mixed"][2])  # None in a float column, as _add_info's assignment
    assert _batched_infos([{"d": {"x": 1}}, {"d": {"x": 2}}], 2) is None
    assert _batched_infos([{"final_obs": 1}, {"final_obs": 2}], 2) is None


def test_the_shared_block_carries_every_array_and_the_rest():
    """A value through a shared block, as one process writes it and the other reads it: equal
    arrays (dtype, shape, key order), enums as enums, other objects pickled beside them; the
    layout sent only when it changes; a value the block cannot hold sent whole."""
    import multiprocessing as mp

    from dm_env import StepType

    from mjlos.tasks.worker_link import SharedBlock

    raw = mp.get_context().RawArray("B", 4096)
    writer, reader = SharedBlock(raw), SharedBlock(raw)

    def through(value):
        msg = writer.message(value)
        return msg, (reader.read(*msg[1:]) if msg[0] == "block" else msg[1])

    def same(a, b):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            if isinstance(x, dict):
                assert list(x) == list(y)
                same(list(x.values()), list(y.values()))
            elif isinstance(x, np.ndarray):
                assert x.dtype == y.dtype and x.shape == y.shape
                assert np.array_equal(x, y) if x.dtype != object else list(x) == list(y)
                if x.dtype == object:
                    assert all(type(u) is type(v) for u, v in zip(x, y))
            else:
                assert x == y

    obs = {"pos": np.arange(6.0).reshape(2, 3), "img": np.arange(8, dtype=np.uint8)}
    kinds = np.array([StepType.FIRST, StepType.MID], dtype=object)
    names = np.array(["first", None], dtype=object)
    step = (obs, np.array([1.0, -2.0]), np.array([True, False]),
            {"k": kinds, "n": names, "c": np.ones(2)})  # fmt: skip
    msg, got = through(step)
    assert msg[1] is not None and len(msg[2]) == 1  # a new layout; only the strings pickled
    same(got, step)
    assert got[3]["k"][0] is StepType.FIRST
    step2 = ({k: v + 1 for k, v in obs.items()}, *step[1:3], {**step[3], "k": kinds[::-1]})
    msg, got = through(step2)
    assert msg[1] is None  # the same layout: only the strings go through the pipe
    same(got, step2)
    big = (np.zeros(1000), {})  # 8 000 bytes: more than the block
    msg, got = through(big)
    assert msg[0] == "whole"
    same(got, big)
    msg, got = through(step2)  # back in the block, its layout sent again
    assert msg[0] == "block" and msg[1] is not None
    same(got, step2)


def test_a_failed_local_step_still_reads_the_workers_answer():
    """The main process's own share fails (a NaN action) while the worker's succeeds: its
    answer, whose layout is new (a step's infos after the reset's), is still read, so the next
    step's answer is the worker's and typed as a step's."""
    env = make_vector("level0_kinematic", 2, workers=2, normalize_actions=True)
    ref = make_vector("level0_kinematic", 2, workers=1, normalize_actions=True)
    try:
        env.reset(seed=4)
        ref.reset(seed=4)
        bad = np.zeros((2, 5))
        bad[0, 1] = np.nan
        with pytest.raises(InputError, match=r"action\[1\]"):
            env.step(bad)
        got = env.step(np.zeros((2, 5)))[4]
        want = ref.step(np.zeros((2, 5)))[4]
        assert list(got) == list(want)
        assert {k: v.dtype for k, v in got.items()} == {k: v.dtype for k, v in want.items()}
        assert list(got["world_seed"]) == [4, 5]
    finally:
        env.close()
        ref.close()


def test_a_dead_worker_is_a_clear_error_and_an_orphan_exits():
    """A worker killed mid-run: the next step names it (process, exit code) within seconds,
    as does every later call, and close() returns. A main process that dies leaves no worker
    behind: each notices within a second that its parent is gone."""
    import subprocess
    import sys

    for steps_before in (0, 1):  # the next step's actions through the pipe (a new layout), or
        env = make_vector("level0_kinematic", 2, workers=2, normalize_actions=True)
        try:  # in the block, only the semaphore: the worker is found dead waiting for it
            env.reset(seed=0)
            for _ in range(steps_before):
                env.step(np.zeros((2, 5)))
            p = env._procs[0]
            os.kill(p.pid, signal.SIGKILL)
            p.join(timeout=10)  # dead and reaped before the step
            t0 = time.perf_counter()
            with pytest.raises(RuntimeError, match=rf"process {p.pid}\) died \(exit code -9\)"):
                env.step(np.zeros((2, 5)))
            assert time.perf_counter() - t0 < 10.0  # not a hang: the check runs every 0.5 s
            with pytest.raises(RuntimeError, match="died"):
                env.step(np.zeros((2, 5)))
        finally:
            env.close()
    script = (
        "import os, sys\n"
        "from mjlos.tasks.vector import make_vector\n"
        "env = make_vector('level0_kinematic', 2, workers=2, normalize_actions=True)\n"
        "env.reset(seed=0)\n"
        "print(env._procs[0].pid, flush=True)\n"
        "os._exit(0)\n"  # no clean-up: the daemon worker is not terminated
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120, check=True)  # fmt: skip
    orphan = int(out.stdout.split()[-1])
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        try:
            os.kill(orphan, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        os.kill(orphan, signal.SIGKILL)
        pytest.fail(f"the orphaned worker {orphan} was still running after 10 s")


class _SlowOnCue(gymnasium.Wrapper):
    """A step whose action starts with ``CUE`` sleeps ``SLEEP_S`` first (a worker that is
    busy)."""

    CUE, SLEEP_S = 0.123, 2.0

    def step(self, action):
        if action[0] == self.CUE:
            time.sleep(self.SLEEP_S)
        return self.env.step(action)


class _StuckOnCue(_SlowOnCue):
    SLEEP_S = 600.0


class _Then:
    """A semaphore that calls ``after()`` once, after its first release or successful acquire."""

    def __init__(self, sem, after) -> None:
        self._sem, self._after = sem, after

    def _once(self) -> None:
        after, self._after = self._after, None
        if after is not None:
            after()

    def release(self) -> None:
        self._sem.release()
        self._once()

    def acquire(self, *args, **kwargs) -> bool:
        ok = self._sem.acquire(*args, **kwargs)
        if ok:
            self._once()
        return ok


@pytest.mark.parametrize("where", ["local share", "announced", "taken", "waiting"])
def test_an_interrupted_step_leaves_no_answer_behind(where):
    """A Ctrl-C (a KeyboardInterrupt; a real SIGINT but for the first case) anywhere in a step:
    while the main process steps its own share, just after the worker's command is announced,
    just after its answer is taken, or while waiting for a worker still busy (raised then, not
    once it answers). The next step's answer is the worker's copies after both actions, checked
    against those copies stepped alone: no answer is left unread, or read twice."""
    from functools import partial

    from mjlos.tasks.gym import make

    kw = dict(normalize_actions=True, flatten=True)
    fns = [lambda i=i: _SlowOnCue(make("level0_kinematic", seed=i, **kw)) for i in range(4)]
    sigint = lambda: os.kill(os.getpid(), signal.SIGINT)  # noqa: E731
    before = signal.signal(signal.SIGINT, signal.default_int_handler)  # Python's own, first
    env = WorkerVectorEnv(fns, workers=2)
    ref = BatchedSyncVectorEnv([partial(make, "level0_kinematic", seed=i, **kw) for i in (2, 3)])
    try:
        env.reset(seed=0)
        ref.reset(seed=2)  # the worker's share: environments 2 and 3
        rng = np.random.default_rng(1)
        first, second = rng.uniform(-1, 1, (2, 4, 5))
        link, real = env._links[0], env._local.step
        if where == "local share":
            env._local.step = lambda actions: (_ for _ in ()).throw(KeyboardInterrupt)
        elif where == "announced":
            link._sem_out = _Then(link._sem_out, sigint)
        elif where == "taken":
            link._sem_in = _Then(link._sem_in, sigint)
        else:
            first[2, 0] = _SlowOnCue.CUE  # the worker's first copy sleeps 2 s
            threading.Timer(0.3, sigint).start()
        t0 = time.monotonic()
        with pytest.raises(KeyboardInterrupt):
            env.step(first)
        if where == "waiting":
            assert time.monotonic() - t0 < 1.5  # not held until the worker answered
        assert link.unanswered == (where != "taken")  # (else the next step would hang)
        env._local.step = real
        got = env.step(second)
        ref.step(first[2:])
        want = ref.step(second[2:])
        assert np.array_equal(got[0][2:], want[0]) and np.array_equal(got[1][2:], want[1])
        assert list(got[4]["world_seed"]) == [0, 1, 2, 3]
    finally:
        env.close()
        ref.close()
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # put back
        signal.signal(signal.SIGINT, before)


def test_spin_s_is_checked():
    from functools import partial

    from mjlos.tasks.gym import make

    for bad in (-1e-3, 2.0, float("nan"), "1ms", True):
        with pytest.raises(InputError, match="spin_s"):
            WorkerVectorEnv([partial(make, "level0_kinematic")] * 2, spin_s=bad)


class _AddedInfo(gymnasium.Wrapper):
    """Adds ``extra(steps)`` (a dict; ``steps`` counted from ``start``) to every step's info."""

    def __init__(self, env, extra, start: int = 0):
        super().__init__(env)
        self._extra, self._steps = extra, start

    def step(self, action):
        obs, reward, term, trunc, info = self.env.step(action)
        self._steps += 1
        return obs, reward, term, trunc, {**info, **self._extra(self._steps)}


def _added_info_env(seed: int, extra, start: int = 0):
    from mjlos.tasks.gym import make

    env = make("level0_kinematic", seed=seed, normalize_actions=True, flatten=True)
    return _AddedInfo(env, extra, start)


def _unpicklable_then_text(steps: int) -> dict:
    """From the second step on: a function (it cannot be pickled), then text."""
    return {} if steps < 2 else {"extra": (lambda: None) if steps == 2 else "text"}


def _nested_every_other(steps: int) -> dict:
    """A dict value (``_add_info`` nests it), in every other step only."""
    return {"nested": {"steps": steps, "even": True}} if steps % 2 == 0 else {}


def test_an_answer_that_cannot_be_pickled_is_an_error_and_the_next_one_arrives():
    """A worker's info value that cannot be pickled is a clear error naming it; the next answer,
    with the same keys but a value that can, arrives whole (its layout was never seen)."""
    from functools import partial

    fns = [partial(_added_info_env, i, _unpicklable_then_text) for i in range(2)]
    env = WorkerVectorEnv(fns, workers=2)
    try:
        env.reset(seed=0)
        env.step(np.zeros((2, 5)))
        with pytest.raises(RuntimeError, match=r"(?s)a vector worker failed:.*pickle"):
            env.step(np.zeros((2, 5)))
        info = env.step(np.zeros((2, 5)))[4]
        assert list(info["extra"]) == ["text", "text"] and list(info["world_seed"]) == [0, 1]
    finally:
        env.close()


def test_dict_infos_merge_like_the_sync_one():
    """A dict info value, present in some copies and not others: nested arrays and masks over
    all the copies, as Gymnasium's ``SyncVectorEnv`` makes them."""
    from functools import partial

    from gymnasium.vector import SyncVectorEnv

    # the copies out of step: in each step some have the key and some not
    fns = [partial(_added_info_env, i, _nested_every_other, i % 2) for i in range(3)]
    a, b = SyncVectorEnv(fns), WorkerVectorEnv(fns, workers=2)
    try:
        a.reset(seed=0)
        b.reset(seed=0)
        for _ in range(3):
            act = np.zeros((3, 5))
            ia, ib = a.step(act)[4], b.step(act)[4]
            assert "nested" in ia and _same(ia, ib)
            assert list(ia["nested"]) == list(ib["nested"])
    finally:
        a.close()
        b.close()


def test_the_batched_finish_stacks_a_camera_image_as_the_sync_one():
    """A uint8 camera image among the observations, which is not packed (flattened: upcast
    into the float batch, as ``gymnasium.spaces.flatten``) and as the Dict: the same batches
    as Gymnasium's ``SyncVectorEnv`` of the same environments, through an episode end."""
    from functools import partial

    from gymnasium.vector import SyncVectorEnv

    from mjlos.tasks.gym import make

    for flatten in (True, False):
        kw = dict(flatten=flatten, max_steps=3, camera="uav_view", camera_size=16)
        fns = [partial(make, "level0_kinematic", seed=i, **kw) for i in range(2)]
        a, c = SyncVectorEnv(fns), BatchedSyncVectorEnv(fns)
        try:
            assert all(_same(x, z) for x, z in zip(a.reset(seed=1), c.reset(seed=1)))
            for _ in range(5):
                act = np.full((2, 5), 0.5)
                ra, rc = a.step(act), c.step(act)
                assert all(_same(x, z) for x, z in zip(ra, rc))
            assert c._packing is False  # stacked per environment
            pixels = rc[0] if flatten else rc[0]["pixels"]
            assert pixels.dtype == (np.float64 if flatten else np.uint8) and pixels.max() > 0
        finally:
            a.close()
            c.close()


@pytest.mark.parametrize("flatten", [True, False])
def test_packed_steps_are_the_sync_ones_with_noise_and_an_appearing_tower(flatten):
    """The packed steps (:meth:`GymEnvironment.step_packed`) on ``level2_kinematic``, whose
    positions are observed with noise drawn from each task's random state and whose tower
    appears at 20 s: the same batches as Gymnasium's ``SyncVectorEnv``, bit for bit, through
    episode ends (100 steps of 40: the tower, at step 200 of an episode, is reached through
    ``max_steps=220`` on a second pair)."""
    from functools import partial

    from gymnasium.vector import SyncVectorEnv

    from mjlos.tasks.gym import make

    for max_steps, steps in ((40, 100), (220, 230)):
        kw = dict(normalize_actions=True, flatten=flatten, max_steps=max_steps)
        fns = [partial(make, "level2_kinematic", seed=i, **kw) for i in range(3)]
        a, c = SyncVectorEnv(fns), BatchedSyncVectorEnv(fns)
        try:
            assert all(_same(x, z) for x, z in zip(a.reset(seed=4), c.reset(seed=4)))
            rng = np.random.default_rng(1)
            appeared = False
            for _ in range(steps):
                act = rng.uniform(-0.3, 0.3, (3, 5))
                ra, rc = a.step(act), c.step(act)
                assert all(_same(x, z) for x, z in zip(ra, rc))
                appeared |= any(env.unwrapped._env.task.scene.present.all() for env in c.envs)
            assert c._packing
            if max_steps > 200:
                assert appeared
        finally:
            a.close()
            c.close()


def test_the_flat_observation_is_gymnasiums_flattening_of_the_dict_one():
    """``flatten=True`` takes the flat ``Box`` from the packed vector, by index: against
    ``gymnasium.spaces.flatten`` of the Dict observation of the same task, seed and actions
    (``level2``, noise and tower included), single and batched, through episode ends."""
    from functools import partial

    import gymnasium

    from mjlos.tasks.gym import make

    kw = dict(normalize_actions=True, max_steps=30)
    flat, plain = (
        make("level2_kinematic", seed=1, flatten=True, **kw),
        make("level2_kinematic", seed=1, **kw),
    )
    space = plain.observation_space
    vf, vd = (
        BatchedSyncVectorEnv(
            [partial(make, "level2_kinematic", seed=i, flatten=f, **kw) for i in (0, 1)]
        )
        for f in (True, False)
    )
    try:
        (a, _), (b, _) = flat.reset(seed=2), plain.reset(seed=2)
        assert np.array_equal(a, gymnasium.spaces.flatten(space, b))
        batches = [(vf.reset(seed=0)[0], vd.reset(seed=0)[0])]
        rng = np.random.default_rng(3)
        ends = 0
        for _ in range(70):
            act = rng.uniform(-1, 1, (2, 5))
            a, _, terminated, truncated, _ = flat.step(act[0])
            b = plain.step(act[0])[0]
            assert a.dtype == np.float64 and np.array_equal(a, gymnasium.spaces.flatten(space, b))
            if terminated or truncated:
                ends += 1
                (a, _), (b, _) = flat.reset(), plain.reset()
                assert np.array_equal(a, gymnasium.spaces.flatten(space, b))
            batches.append((vf.step(act)[0], vd.step(act)[0]))
        assert ends == 2
        for fa, da in batches:
            for i in range(2):
                row = gymnasium.spaces.flatten(space, {k: v[i] for k, v in da.items()})
                assert np.array_equal(fa[i], row)
    finally:
        for env in (flat, plain, vf, vd):
            env.close()


def test_close_stops_a_worker_stuck_in_its_step(monkeypatch):
    """A worker that does not answer (an environment's step that never returns, the call
    interrupted by a Ctrl-C): ``close()`` waits ``CLOSE_TIMEOUT_S`` for it, then terminates it,
    instead of waiting forever."""
    from mjlos.tasks import vector
    from mjlos.tasks.gym import make

    monkeypatch.setattr(vector, "CLOSE_TIMEOUT_S", 0.5)
    fns = [lambda i=i: _StuckOnCue(make("level0_kinematic", seed=i)) for i in range(2)]
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    env = WorkerVectorEnv(fns, workers=2)
    try:
        env.reset(seed=0)
        stuck = np.zeros((2, 5))
        stuck[1, 0] = _StuckOnCue.CUE
        threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
        with pytest.raises(KeyboardInterrupt):
            env.step(stuck)
        t0 = time.monotonic()
        env.close()
        assert time.monotonic() - t0 < 5.0  # 0.5 s, then terminated (not 600 s)
        assert not env._procs[0].is_alive() and env._procs[0].exitcode == -signal.SIGTERM
    finally:
        env.close()
        signal.signal(signal.SIGINT, before)


def test_the_bench_helpers_leave_a_ctrl_c_to_the_main_process():
    """``mjlos bench --env``'s ceiling process ignores SIGINT (a terminal sends it to the whole
    process group; the main process prints its one line and exits 130) and still steps after
    one; ``close()`` copes with one that has died."""
    from mjlos.experiments.bench import _Ceiling

    ceiling = _Ceiling(1, "level0_kinematic", {})
    try:
        p = ceiling._procs[0]
        os.kill(p.pid, signal.SIGINT)
        assert ceiling(20) > 0 and p.is_alive()
        p.kill()
        p.join(timeout=10)
    finally:
        ceiling.close()
    assert not any(q.is_alive() for q in ceiling._procs)


def test_a_ctrl_c_held_back_is_raised_at_the_end_and_spares_a_forked_child():
    """``SIGINT_HOLD.held_back()``: a SIGINT inside the block is raised at its end, not where it
    came; a process forked inside inherits the hold, so a SIGINT sent to it there (a terminal's
    Ctrl-C reaches the whole process group) does not kill it; Python's handler is back after."""
    import multiprocessing as mp

    from mjlos.tasks.worker_link import SIGINT_HOLD

    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    reached = False
    try:
        with pytest.raises(KeyboardInterrupt):
            with SIGINT_HOLD.held_back():
                child = mp.get_context("fork").Process(target=time.sleep, args=(1.0,))
                child.start()
                os.kill(child.pid, signal.SIGINT)
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.2)  # delivered meanwhile, and held
                reached = True
        assert reached
        child.join(timeout=10)
        assert child.exitcode == 0  # its SIGINT was held, never raised
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, before)


def test_a_failed_start_leaves_no_worker_and_the_handler_as_it_was():
    """The second of two workers cannot start (a lambda cannot be pickled for a spawned
    process): the error is raised from the constructor, the first worker (started) is closed,
    no process is left and the SIGINT handler is Python's again."""
    import multiprocessing as mp
    from functools import partial

    from mjlos.tasks.gym import make

    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        fns = [partial(make, "level0_kinematic", seed=i) for i in range(2)]
        fns.append(lambda: make("level0_kinematic", seed=2))  # the second worker's share
        with pytest.raises(Exception, match="pickle"):
            WorkerVectorEnv(fns, workers=3, context="spawn")
        assert mp.active_children() == []
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, before)
