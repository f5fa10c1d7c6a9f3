"""Vector environments of the mjlos tasks that are worth their processes on a few cores.

Gymnasium's ``AsyncVectorEnv`` runs one process per environment and pays a round trip through a
pipe, and the main process's stacking of every ``info`` key, per environment per step; an mjlos
step costs about half a millisecond, so on two cores that overhead ate the gain (measured: ×2 async
gave 0.27× a single environment's steps/s). :class:`WorkerVectorEnv` runs ``workers`` processes,
each stepping its share of the environments as a :class:`BatchedSyncVectorEnv` (Gymnasium's
``SyncVectorEnv``, batching faster) and answering once per step for all of them, so the round
trip is paid per worker, not per environment; the actions and the answers travel in shared
memory, not through the pipe (:mod:`mjlos.tasks.worker_link`). With ``local=True`` (the default)
the main process is one of the workers: it sends the step to the others, steps its own share
meanwhile, then gathers theirs, so ``workers=2`` on two cores is one extra process, not two. A
worker that dies is a clear error at the next call; one whose main process dies exits within a
second. A Ctrl-C is the main process's alone (the workers ignore SIGINT): the call it
interrupts leaves no answer behind, half read or unread, and ``close()`` stops a worker that
does not answer within :data:`CLOSE_TIMEOUT_S`. Its semantics are the ``SyncVectorEnv``'s over
all the environments (the same batched spaces, the next-step autoreset, ``reset(seed=s)``
seeding environment ``i`` with ``s + i``), which a test checks step for step. ``mjlos bench
--env`` measures both.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import time
import traceback
from collections.abc import Callable, Sequence
from copy import deepcopy
from functools import partial

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv
from gymnasium.vector.utils import batch_space, concatenate

from mjlos.errors import InputError
from mjlos.tasks import worker_link
from mjlos.tasks.gym import INFO_KEYS, GymEnvironment, make
from mjlos.tasks.worker_link import SIGINT_HOLD, Link, WorkerGone, block_bytes, parent_alive

__all__ = ["SPIN_S", "BatchedSyncVectorEnv", "WorkerVectorEnv", "make_vector"]

CLOSE_TIMEOUT_S = 10.0  # s: how long close() waits for a worker to end before terminating it
SPIN_S = 5e-4  # s: how long each side of a link spins before it sleeps (worker_link)


def _info_array(value, n: int) -> np.ndarray:
    """The batch array ``VectorEnv._add_info`` makes for a key whose first value is ``value``."""
    if type(value) in (int, float, bool) or isinstance(value, np.number):
        return np.zeros(n, dtype=type(value))
    if isinstance(value, np.ndarray):
        return np.zeros((n, *value.shape), dtype=value.dtype)
    return np.full(n, fill_value=None, dtype=object)


def _batched_infos(infos: list[dict], n: int) -> dict | None:
    """``VectorEnv._add_info`` of every environment's ``infos[i]`` in turn, built key by key:
    each key's array (typed by its first value) and its ``_key`` mask, in the same order. None
    where a value is a dict or a ``final_obs`` (the caller then adds them one by one)."""
    keys = tuple(infos[0]) if infos else ()
    if not all(tuple(info) == keys for info in infos):
        return _batched_infos_by_env(infos, n)
    if "final_obs" in keys:
        return None
    return _batched_columns(keys, list(zip(*(info.values() for info in infos))), n)


def _batched_columns(keys: tuple, columns: list[tuple], n: int) -> dict | None:
    """:func:`_batched_infos` of infos with these ``keys``, whose values are ``columns[k][i]``
    (key ``k``, environment ``i``). None where a value is a dict."""
    out, full = {}, np.ones(n, dtype=np.bool_)
    for key, column in zip(keys, columns):
        array = _column(column)
        if array is None:
            if any(isinstance(v, dict) for v in column):
                return None
            array = _info_array(column[0], n)
            for i, value in enumerate(column):
                array[i] = value
        out[key], out[f"_{key}"] = array, full.copy()
    return out


def _column(values: tuple) -> np.ndarray | None:
    """``_info_array(values[0], n)`` filled value by value, in one call where every value has
    the first's type (and arrays its shape and dtype); else, or for dicts, None."""
    first = values[0]
    kind = type(first)
    if len(set(map(type, values))) != 1 or isinstance(first, dict):
        return None
    if kind in (int, float, bool) or isinstance(first, np.number):
        return np.array(values, dtype=kind)
    if kind is np.ndarray:
        return np.stack(values) if len({(v.shape, v.dtype) for v in values}) == 1 else None
    array = np.empty(len(values), dtype=object)  # every other type: _info_array's object array
    for i, value in enumerate(values):
        array[i] = value
    return array


def _batched_infos_by_env(infos: list[dict], n: int) -> dict | None:
    """:func:`_batched_infos` where the environments' keys differ: value by value."""
    columns: dict[str, list] = {}
    for i, info in enumerate(infos):
        for key, value in info.items():
            if key == "final_obs" or isinstance(value, dict):
                return None
            columns.setdefault(key, []).append((i, value))
    out = {}
    for key, column in columns.items():
        array = _info_array(column[0][1], n)
        mask = np.zeros(n, dtype=np.bool_)
        for i, value in column:
            array[i] = value
            mask[i] = True
        out[key], out[f"_{key}"] = array, mask
    return out


class BatchedSyncVectorEnv(SyncVectorEnv):
    """Gymnasium's ``SyncVectorEnv`` with the same results, batching faster: the step's infos
    are merged key by key once all the environments have stepped, not environment by
    environment, and a Box or a Dict of Boxes is stacked straight into the batch (with the tasks'
    ten info keys, batching took 12 % of a kinematic vector step with flat observations and 19 %
    with the Dict in Gymnasium's; 6 % and 13 % here). The mjlos environments
    (:class:`~mjlos.tasks.gym.GymEnvironment`, without a camera) step packed: each writes its
    observation's numbers into a row of one array (:meth:`~mjlos.tasks.gym.GymEnvironment.step_packed`),
    no dict per step, and the batch is taken from it at once. Other autoreset modes are
    Gymnasium's own."""

    def step(self, actions):
        if self.autoreset_mode != AutoresetMode.NEXT_STEP:
            return super().step(actions)
        if len(actions) != self.num_envs:
            raise InputError(f"actions: expected {self.num_envs} rows, got {len(actions)}")
        if self._packing is None:
            self._packing = _packing(self.envs)
        if self._packing:
            merged = self._step_packed(actions)
        else:
            merged = self._step_each(actions)
        self._autoreset_envs = np.logical_or(self._terminations, self._truncations)
        return (
            deepcopy(self._observations) if self.copy else self._observations,
            np.copy(self._rewards),
            np.copy(self._terminations),
            np.copy(self._truncations),
            merged,
        )

    def _step_each(self, actions) -> dict:
        """Gymnasium's step of every environment in turn; the merged infos."""
        obs, infos = self._env_obs, []
        for i, env in enumerate(self.envs):
            if self._autoreset_envs[i]:
                obs[i], info = env.reset()
                self._rewards[i] = 0.0
                self._terminations[i] = False
                self._truncations[i] = False
            else:
                (obs[i], self._rewards[i], self._terminations[i],
                 self._truncations[i], info) = env.step(actions[i])  # fmt: skip
            infos.append(info)
        self._observations = self._stack(obs)
        merged = _batched_infos(infos, self.num_envs)
        if merged is None:
            merged = {}
            for i, info in enumerate(infos):
                merged = self._add_info(merged, info, i)
        return merged

    def _step_packed(self, actions) -> dict:
        """The mjlos environments' packed steps (:meth:`GymEnvironment.step_packed`), each into
        its row; the batch observation taken from the rows, the infos batched from their
        values."""
        rows, values = self._packing[0], []
        for i, env in enumerate(self.envs):
            if self._autoreset_envs[i]:
                values.append(env.reset_packed(rows[i]))
                self._rewards[i] = 0.0
                self._terminations[i] = False
                self._truncations[i] = False
            else:
                (self._rewards[i], self._terminations[i], self._truncations[i],
                 v) = env.step_packed(actions[i], rows[i])  # fmt: skip
                values.append(v)
        self._unpack()
        # never None: no info value of an mjlos environment is a dict
        return _batched_columns(INFO_KEYS, list(zip(*values)), self.num_envs)

    # (each environment's row of the packed batch, the batch, where the batch observation lies
    # in it), False where the environments do not all pack (not yet known: None)
    _packing: tuple | bool | None = None

    def _unpack(self) -> None:
        """The batch observation from the packed rows: one ``take`` for a flat ``Box``, one
        copy per key for a Dict."""
        _, packed, where = self._packing
        if isinstance(where, np.ndarray):
            np.take(packed, where, axis=1, out=self._observations)
            return
        n = self.num_envs
        for name, (a, shape) in where.items():
            self._observations[name][...] = packed[:, a : a + math.prod(shape)].reshape(n, *shape)

    def _stack(self, obs: list):
        """``concatenate(single_observation_space, obs, into the batch)``: ``np.stack`` per Box."""
        space, out = self.single_observation_space, self._observations
        if type(space) is gymnasium.spaces.Box:
            return np.stack(obs, axis=0, out=out)
        if type(space) is gymnasium.spaces.Dict and all(
            type(s) is gymnasium.spaces.Box for s in space.values()
        ):
            return {k: np.stack([o[k] for o in obs], axis=0, out=out[k]) for k in space.keys()}
        return concatenate(space, obs, out)


def _packing(envs: list) -> tuple | bool:
    """:attr:`BatchedSyncVectorEnv._packing` for ``envs``: whether they are all mjlos
    environments whose observations pack the same way (:attr:`GymEnvironment.packed`)."""
    if not all(type(env) is GymEnvironment for env in envs):
        return False
    first, *others = (env.packed for env in envs)
    if first is None or not all(p is not None and _same_packing(p, first) for p in others):
        return False
    size, where = first
    packed = np.zeros((len(envs), size))
    return list(packed), packed, where


def _same_packing(p: tuple, q: tuple) -> bool:
    if isinstance(q[1], np.ndarray):
        return p[0] == q[0] and np.array_equal(p[1], q[1])
    return p == q


def _worker(conn, env_fns, ctl, cmd, ans, spin_s: float) -> None:
    worker_link.ignore_sigint()  # a Ctrl-C is the main process's to handle
    link = Link(conn, ctl, out=(*ans, 1), into=(*cmd, 0), usual=("ok", "step"), spin_s=spin_s,
                alive=parent_alive(os.getppid()))  # fmt: skip
    env = BatchedSyncVectorEnv(env_fns, copy=False)  # its batch is copied into the block
    try:
        while True:
            try:
                what, arg = link.get()
            except WorkerGone:  # the main process died
                return
            try:
                if what == "step":
                    out = env.step(arg[0].copy())  # a view of the block: the copies may keep it
                elif what == "reset":
                    out = env.reset(seed=arg[0], options=arg[1])
                elif what == "close":
                    link.put("closed", ())
                    return
                else:
                    raise InputError(f"vector worker: unknown command {what!r}")
                link.put("ok", out)
            except Exception as e:  # sent to the main process, raised there
                tb = traceback.format_exc()
                try:
                    link.put("error", (e, tb))
                except Exception:  # the exception itself cannot be pickled: its text can
                    link.put("error", (RuntimeError(str(e)), tb))
    finally:
        env.close()
        conn.close()


def _concat(space: gymnasium.Space, parts: list):
    """Batched observations of ``space`` from several workers, in order."""
    if isinstance(space, gymnasium.spaces.Dict):
        return {k: _concat(space[k], [p[k] for p in parts]) for k in space.keys()}
    return np.concatenate(parts, axis=0)


def _merge_infos(infos: list[dict], sizes: list[int]) -> dict:
    """The ``SyncVectorEnv`` infos of the workers as one: every key over all environments, with
    zeros (and a False ``_key`` mask) where a worker had no value; a dict (``_add_info``'s for a
    dict value) merged the same way."""
    keys = infos[0].keys()
    if all(info.keys() == keys for info in infos) and not any(
        isinstance(v, dict) for v in infos[0].values()
    ):  # the usual case: every share has every key
        return {k: np.concatenate([info[k] for info in infos], axis=0) for k in keys}
    out = {}
    for k in dict.fromkeys(k for info in infos for k in info):
        values = [info.get(k) for info in infos]
        if any(isinstance(v, dict) for v in values):
            out[k] = _merge_infos([v if isinstance(v, dict) else {} for v in values], sizes)
            continue
        template = next(np.asarray(v) for v in values if v is not None)
        parts = [
            np.asarray(v) if v is not None else np.zeros((n, *template.shape[1:]), template.dtype)
            for v, n in zip(values, sizes)
        ]
        out[k] = np.concatenate(parts, axis=0)
    return out


class WorkerVectorEnv(VectorEnv):
    """``len(env_fns)`` environments stepped by ``workers`` processes (module doc); each side of
    a link to a worker waits by spinning up to ``spin_s`` seconds (:data:`SPIN_S` by default;
    0: sleep at once), then sleeps (:mod:`mjlos.tasks.worker_link`)."""

    def __init__(self, env_fns: Sequence[Callable[[], gymnasium.Env]], workers: int = 2,
                 context: str | None = None, local: bool = True,
                 spin_s: float = SPIN_S):  # fmt: skip
        n = len(env_fns)
        if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= n:
            raise InputError(
                f"workers: expected an integer in [1, {n}] (the envs), got {workers!r}"
            )
        if (
            isinstance(spin_s, bool)
            or not isinstance(spin_s, int | float)
            or not (math.isfinite(spin_s) and 0 <= spin_s <= 1)
        ):
            raise InputError(f"spin_s: expected seconds in [0, 1], got {spin_s!r}")
        probe = env_fns[0]()
        self.single_observation_space = probe.observation_space
        self.single_action_space = probe.action_space
        self.metadata = dict(
            probe.metadata, autoreset_mode=gymnasium.vector.AutoresetMode.NEXT_STEP
        )
        self.render_mode = probe.render_mode
        self.spec = probe.spec
        probe.close()
        self.num_envs = n
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        bounds = np.linspace(0, n, workers + 1).round().astype(int)
        self._slices = [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]
        self._sizes = [s.stop - s.start for s in self._slices]
        self.closed = False
        self._broken: str | None = None  # why, once a worker has died
        self._local, self._links, self._procs, self._holds_sigint = None, [], [], False
        ctx = mp.get_context(context)
        # the first share in this process (local), the others each in a process of its own
        if local:
            self._local = BatchedSyncVectorEnv(list(env_fns[self._slices[0]]), copy=False)
        self._holds_sigint = SIGINT_HOLD.install()  # a Ctrl-C never splits a message
        try:
            with SIGINT_HOLD.held_back():  # nor kills a worker before it ignores SIGINT
                self._start_workers(env_fns, ctx, local, spin_s)
        except BaseException:
            self.close_extras()
            raise

    def _start_workers(self, env_fns, ctx, local: bool, spin_s: float) -> None:
        for s in self._slices[1:] if local else self._slices:
            m = s.stop - s.start
            parent, child = ctx.Pipe()
            ctl = ctx.RawArray("i", 2)
            cmd = (ctx.RawArray("B", block_bytes(self.single_action_space, m, 4096)),
                   ctx.Semaphore(0))  # fmt: skip
            ans = (ctx.RawArray("B", block_bytes(self.single_observation_space, m, 65536)),
                   ctx.Semaphore(0))  # fmt: skip
            p = ctx.Process(target=_worker, args=(child, list(env_fns[s]), ctl, cmd, ans, spin_s),
                            daemon=True)  # fmt: skip
            p.start()
            child.close()
            self._procs.append(p)
            link = Link(parent, ctl, out=(*cmd, 0), into=(*ans, 1), usual=("step", "ok"),
                        spin_s=spin_s, alive=p.is_alive, hold_sigint=True)  # fmt: skip
            self._links.append(link)

    def _ask(self, cmd: str, args: list) -> list:
        """Every share's answer to ``cmd`` with its argument (a tuple) in ``args``, in order:
        the workers' sent first, the local share's computed while they work."""
        if self.closed:
            raise InputError(f"{cmd}(): the vector environment is closed; make a new one")
        if self._broken is not None:
            raise RuntimeError(self._broken)
        for w, link in enumerate(self._links):  # answers an interrupted call left unread
            while link.unanswered > 0:
                self._get(w)
        remote = args[1:] if self._local is not None else args
        for w, (link, a) in enumerate(zip(self._links, remote)):
            try:
                link.put(cmd, a)
            except WorkerGone:
                self._died(w)
        out, failed = [], None
        if self._local is not None:
            try:
                if cmd == "reset":
                    out.append(self._local.reset(seed=args[0][0], options=args[0][1]))
                else:
                    out.append(self._local.step(args[0][0]))
            except Exception as e:
                failed = e
        errors = []
        for w in range(len(self._links)):  # every answer read, even after a failure: else
            status, value = self._get(w)  # it would be read as the next call's
            (errors if status == "error" else out).append(value)
        if failed is not None:
            raise failed
        if errors:
            exc, tb = errors[0]
            if isinstance(exc, InputError):  # bad input: the same one-line error here
                raise InputError(str(exc))
            raise RuntimeError(f"a vector worker failed:\n{tb}")
        return out

    def _get(self, w: int) -> tuple[str, tuple]:
        """Worker ``w``'s answer; a RuntimeError, for this and every later call, if it died."""
        try:
            return self._links[w].get()
        except WorkerGone:
            self._died(w)

    def _died(self, w: int):
        """Worker ``w`` has died: this and every later call a RuntimeError naming it."""
        p = self._procs[w]
        p.join(timeout=1.0)
        self._broken = (
            f"vector worker {w} (process {p.pid}) died (exit code {p.exitcode}); "
            "its environments are lost: close this vector environment and make a new one"
        )
        raise RuntimeError(self._broken) from None

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict | None = None):
        """Every environment's reset; ``seed=s`` seeds environment ``i`` with ``s + i``."""
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise InputError(f"seed: expected {self.num_envs} seeds, got {len(seeds)}")
        parts = self._ask("reset", [(seeds[s], options) for s in self._slices])
        obs = _concat(self.single_observation_space, [p[0] for p in parts])
        return obs, _merge_infos([p[1] for p in parts], self._sizes)

    def step(self, actions):
        actions = np.asarray(actions)
        parts = self._ask("step", [(actions[s],) for s in self._slices])
        obs = _concat(self.single_observation_space, [p[0] for p in parts])
        rew, term, trunc = (np.concatenate([p[i] for p in parts]) for i in (1, 2, 3))
        return obs, rew, term, trunc, _merge_infos([p[4] for p in parts], self._sizes)

    def close_extras(self, **kwargs) -> None:
        if self.closed:
            return
        self.closed = True
        if self._holds_sigint:
            SIGINT_HOLD.uninstall()
        if self._local is not None:
            self._local.close()
        for w, p in enumerate(self._procs):
            link = self._links[w] if w < len(self._links) else None  # None: its start failed
            end = time.perf_counter() + (CLOSE_TIMEOUT_S if link is not None else 0.0)
            if link is not None and self._broken is None and p.is_alive():
                try:  # the answers owed, then the worker's own close
                    while link.unanswered > 0:
                        link.get(timeout=end - time.perf_counter())
                    link.put("close", ())
                    link.get(timeout=end - time.perf_counter())
                except (WorkerGone, TimeoutError, OSError):
                    pass
            p.join(timeout=max(0.0, end - time.perf_counter()))
            if p.is_alive():  # stuck (in an environment's step, say): stopped
                p.terminate()
                p.join(timeout=1.0)


def make_vector(name: str, num_envs: int, workers: int = 1, seed: int | None = None,
                **kwargs) -> VectorEnv:  # fmt: skip
    """``num_envs`` copies of task ``name`` (:func:`mjlos.tasks.gym.make` keywords, the
    environment ``i`` built with ``seed + i``): a :class:`BatchedSyncVectorEnv` (Gymnasium's
    ``SyncVectorEnv``, batching faster) for ``workers=1``, else a :class:`WorkerVectorEnv` over
    ``workers`` processes."""
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or not 1 <= num_envs <= 1024:
        raise InputError(f"num_envs: expected an integer in [1, 1024], got {num_envs!r}")
    base = 0 if seed is None else seed
    fns = [partial(make, name, seed=base + i, **kwargs) for i in range(num_envs)]
    return BatchedSyncVectorEnv(fns) if workers == 1 else WorkerVectorEnv(fns, workers)
