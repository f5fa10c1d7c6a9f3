"""Vector environments of the mjlos tasks that are worth their processes on a few cores.

Gymnasium's ``AsyncVectorEnv`` runs one process per environment and pays a round trip through a
pipe, and the main process's stacking of every ``info`` key, per environment per step; an mjlos
step costs about half a millisecond, so on two cores that overhead ate the gain (measured: ×2 async
gave 0.27× a single environment's steps/s). :class:`WorkerVectorEnv` runs ``workers`` processes,
each stepping its share of the environments as a :class:`BatchedSyncVectorEnv` (Gymnasium's
``SyncVectorEnv``, batching faster) and answering once per step for
all of them, so the round trip is paid per worker, not per environment. With ``local=True`` (the
default) the main process is one of the workers: it sends the step to the others, steps its own
share meanwhile, then gathers theirs, so ``workers=2`` on two cores is one extra process, not two,
and no core waits on a pipe. Its semantics are the ``SyncVectorEnv``'s over all the environments
(the same batched spaces, the next-step autoreset, ``reset(seed=s)`` seeding environment ``i`` with
``s + i``), which a test checks step for step. ``mjlos bench --env`` measures both.
"""

from __future__ import annotations

import multiprocessing as mp
import traceback
from collections.abc import Callable, Sequence
from copy import deepcopy

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv
from gymnasium.vector.utils import batch_space, concatenate

from mjlos.errors import InputError

__all__ = ["BatchedSyncVectorEnv", "WorkerVectorEnv", "make_vector"]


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
    with the Dict in Gymnasium's; 6 % and 13 % here). Other autoreset modes are Gymnasium's own."""

    def step(self, actions):
        if self.autoreset_mode != AutoresetMode.NEXT_STEP:
            return super().step(actions)
        if len(actions) != self.num_envs:
            raise InputError(f"actions: expected {self.num_envs} rows, got {len(actions)}")
        infos = []
        for i, env in enumerate(self.envs):
            if self._autoreset_envs[i]:
                self._env_obs[i], info = env.reset()
                self._rewards[i] = 0.0
                self._terminations[i] = False
                self._truncations[i] = False
            else:
                (self._env_obs[i], self._rewards[i], self._terminations[i],
                 self._truncations[i], info) = env.step(actions[i])  # fmt: skip
            infos.append(info)
        merged = _batched_infos(infos, self.num_envs)
        if merged is None:
            merged = {}
            for i, info in enumerate(infos):
                merged = self._add_info(merged, info, i)
        self._observations = self._stack(self._env_obs)
        self._autoreset_envs = np.logical_or(self._terminations, self._truncations)
        return (
            deepcopy(self._observations) if self.copy else self._observations,
            np.copy(self._rewards),
            np.copy(self._terminations),
            np.copy(self._truncations),
            merged,
        )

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


def _worker(conn, env_fns) -> None:
    env = BatchedSyncVectorEnv(env_fns, copy=False)  # its batch is pickled to the main process
    try:
        while True:
            cmd, arg = conn.recv()
            try:
                if cmd == "reset":
                    out = env.reset(seed=arg[0], options=arg[1])
                elif cmd == "step":
                    out = env.step(arg)
                elif cmd == "close":
                    conn.send(("ok", None))
                    return
                else:
                    raise InputError(f"vector worker: unknown command {cmd!r}")
                conn.send(("ok", out))
            except Exception as e:  # sent to the main process, raised there
                conn.send(("error", (e, traceback.format_exc())))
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
    zeros (and a False ``_key`` mask) where a worker had no value."""
    keys = list(dict.fromkeys(k for info in infos for k in info))
    out = {}
    for k in keys:
        arrays = [info.get(k) for info in infos]
        template = next(np.asarray(a) for a in arrays if a is not None)
        parts = [
            np.asarray(a) if a is not None else np.zeros((n, *template.shape[1:]), template.dtype)
            for a, n in zip(arrays, sizes)
        ]
        out[k] = np.concatenate(parts, axis=0)
    return out


class WorkerVectorEnv(VectorEnv):
    """``len(env_fns)`` environments stepped by ``workers`` processes (module doc)."""

    def __init__(self, env_fns: Sequence[Callable[[], gymnasium.Env]], workers: int = 2,
                 context: str | None = None, local: bool = True):  # fmt: skip
        n = len(env_fns)
        if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= n:
            raise InputError(
                f"workers: expected an integer in [1, {n}] (the envs), got {workers!r}"
            )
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
        ctx = mp.get_context(context)
        self._conns, self._procs = [], []
        # the first share in this process (local), the others each in a process of its own
        self._local = (
            BatchedSyncVectorEnv(list(env_fns[self._slices[0]]), copy=False) if local else None
        )
        for s in self._slices[1:] if local else self._slices:
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_worker, args=(child, list(env_fns[s])), daemon=True)
            p.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(p)
        self.closed = False

    def _ask(self, cmd: str, args: list) -> list:
        """Every share's answer to ``cmd`` with its argument in ``args``, in order: the workers'
        sent first, the local share's computed while they work."""
        if self.closed:
            raise InputError(f"{cmd}(): the vector environment is closed; make a new one")
        remote = args[1:] if self._local is not None else args
        for conn, a in zip(self._conns, remote):
            conn.send((cmd, a))
        out = []
        if self._local is not None:
            try:
                if cmd == "reset":
                    out.append(self._local.reset(seed=args[0][0], options=args[0][1]))
                else:
                    out.append(self._local.step(args[0]))
            except Exception:
                for conn in self._conns:  # their answers would be read as the next call's
                    conn.recv()
                raise
        for conn in self._conns:
            status, value = conn.recv()
            if status == "error":
                exc, tb = value
                if isinstance(exc, InputError):  # bad input: the same one-line error here
                    raise InputError(str(exc))
                raise RuntimeError(f"a vector worker failed:\n{tb}")
            out.append(value)
        return out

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
        parts = self._ask("step", [actions[s] for s in self._slices])
        obs = _concat(self.single_observation_space, [p[0] for p in parts])
        rew, term, trunc = (np.concatenate([p[i] for p in parts]) for i in (1, 2, 3))
        return obs, rew, term, trunc, _merge_infos([p[4] for p in parts], self._sizes)

    def close_extras(self, **kwargs) -> None:
        if self.closed:
            return
        if self._local is not None:
            self._local.close()
        for conn in self._conns:
            try:
                conn.send(("close", None))
                conn.recv()
            except (BrokenPipeError, EOFError, OSError):
                pass
        for p in self._procs:
            p.join(timeout=10)
            if p.is_alive():
                p.terminate()
        self.closed = True


def make_vector(name: str, num_envs: int, workers: int = 1, seed: int | None = None,
                **kwargs) -> VectorEnv:  # fmt: skip
    """``num_envs`` copies of task ``name`` (:func:`mjlos.tasks.gym.make` keywords, the
    environment ``i`` built with ``seed + i``): a :class:`BatchedSyncVectorEnv` (Gymnasium's
    ``SyncVectorEnv``, batching faster) for ``workers=1``, else a :class:`WorkerVectorEnv` over
    ``workers`` processes."""
    from functools import partial

    from mjlos.tasks.gym import make

    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or not 1 <= num_envs <= 1024:
        raise InputError(f"num_envs: expected an integer in [1, 1024], got {num_envs!r}")
    base = 0 if seed is None else seed
    fns = [partial(make, name, seed=base + i, **kwargs) for i in range(num_envs)]
    return BatchedSyncVectorEnv(fns) if workers == 1 else WorkerVectorEnv(fns, workers)
