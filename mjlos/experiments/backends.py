"""Where a sweep's jobs run: in this process, a local process pool, or Ray (local or a cluster).

:func:`imap_unordered` maps a picklable top-level function over items and yields
``(index, result)`` as each finishes, so a caller can journal every finished result at once.
Scheduling is left to :mod:`concurrent.futures` or to Ray (``ray.remote`` tasks collected with
``ray.wait``); nothing here schedules by itself. Ray is an optional extra (``mjlos[ray]``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence

from mjlos.errors import InputError

__all__ = ["BACKENDS", "check_backend", "imap_unordered"]

BACKENDS = ("process", "ray")
MAX_JOBS = 4096


def check_backend(backend: str, n_jobs: int, address: str | None = None) -> None:
    """:class:`InputError` for a backend, job count or address that cannot work."""
    if backend not in BACKENDS:
        raise InputError(f"--backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or not 1 <= n_jobs <= MAX_JOBS:
        raise InputError(f"--jobs: expected an integer >= 1 (at most {MAX_JOBS}), got {n_jobs!r}")
    if address is not None and backend != "ray":
        raise InputError(f"--address: only for --backend ray, got --backend {backend}")
    if address is not None and not address.strip():
        raise InputError("--address: expected auto, HOST:PORT or ray://HOST:PORT, got ''")


def imap_unordered(
    fn: Callable,
    items: Sequence,
    n_jobs: int = 1,
    backend: str = "process",
    address: str | None = None,
) -> Iterator[tuple[int, object]]:
    """``(i, fn(items[i]))`` for every item, in the order they finish.

    ``backend="process"``: ``n_jobs == 1`` runs in this process, more in a local process pool.
    ``backend="ray"``: one Ray task per item; with ``address`` (``"auto"``, ``"HOST:PORT"``,
    ``"ray://HOST:PORT"``) on that cluster with all its CPUs, else on a local Ray runtime of
    ``n_jobs`` CPUs. A Ray runtime already initialised by the caller is used as it is. Closing
    the iterator early (an interrupt) cancels what has not finished.
    """
    check_backend(backend, n_jobs, address)
    if backend == "ray":
        return _ray(fn, items, n_jobs, address)
    if n_jobs == 1 or len(items) <= 1:
        return ((i, fn(item)) for i, item in enumerate(items))
    return _pool(fn, items, n_jobs)


def _pool(fn: Callable, items: Sequence, n_jobs: int) -> Iterator[tuple[int, object]]:
    from concurrent.futures import ProcessPoolExecutor, as_completed

    pool = ProcessPoolExecutor(min(n_jobs, len(items)))
    try:
        futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
        for f in as_completed(futures):
            yield futures[f], f.result()
    finally:
        pool.shutdown(
            wait=True, cancel_futures=True
        )  # the running ones finish, the rest never start


def _ray(fn: Callable, items: Sequence, n_jobs: int, address: str | None):
    try:
        import ray
    except ImportError:
        raise InputError(
            "--backend ray: the ray package is not installed (pip install 'mjlos[ray]')"
        ) from None
    started = not ray.is_initialized()
    if started:
        try:
            if address is None:
                ray.init(num_cpus=n_jobs, include_dashboard=False)
            else:
                ray.init(address=address)
        except ConnectionError as e:
            raise InputError(
                f"--address: cannot reach a Ray cluster at {address!r} ({e})"
            ) from None
    return _ray_results(ray, fn, items, started)


def _ray_results(ray, fn: Callable, items: Sequence, started: bool):
    pending: dict = {}
    try:
        task = ray.remote(num_cpus=1)(fn)
        pending = {task.remote(item): i for i, item in enumerate(items)}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                yield pending.pop(ref), ray.get(ref)
    finally:
        for ref in pending:
            ray.cancel(ref)
        if started:
            ray.shutdown()
