"""Atomic file output: write to a temporary file beside the target, then rename over it.

An interrupted run leaves either the previous file or the complete new one, never half of one.
A write the machine refuses (a full disk, a read-only folder) is an :class:`InputError` naming
the file, not a traceback. :func:`check_output` is the one guard every output option passes
before anything runs: a file of the right kind, in a folder that exists and takes files, and
never one of the command's inputs or other outputs.
"""

from __future__ import annotations

import functools
import json
import os
import resource
import sys
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from mjlos.errors import InputError

__all__ = [
    "atomic_output",
    "atomic_savez",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "check_output",
    "ensure_writable_dir",
    "same_file",
    "to_json",
    "write_error",
]


def write_error(path: str | os.PathLike, error: OSError) -> InputError:
    """The one-line error for a failed write of ``path``."""
    return InputError(f"{os.fspath(path)}: cannot write ({error.strerror or error})")


@functools.cache
def _new_file_mode() -> int:
    """The mode ``open`` gives a new file under this process's umask (``mkstemp`` gives 0600)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def _temp_beside(path: Path, suffix: str = ".tmp") -> tuple[int, str]:
    """A new hidden file in ``path``'s folder, ``(fd, name)``: where a write goes before its
    rename, with the mode a plain ``open`` would have given ``path``."""
    # the name cut short, so the temporary one fits where the file's own name does
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:64]}.", suffix=suffix)
    try:
        os.fchmod(fd, _new_file_mode())
    except OSError:  # a file system without modes keeps mkstemp's
        pass
    return fd, tmp


def _replace(path: Path, write) -> Path:
    path = Path(path)
    try:
        fd, tmp = _temp_beside(path)
    except OSError as e:
        raise write_error(path, e) from None
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException as e:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(e, OSError):
            raise write_error(path, e) from None
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return _replace(Path(path), lambda fh: fh.write(text.encode()))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    return _replace(Path(path), lambda fh: fh.write(data))


def atomic_savez(path: str | os.PathLike, **arrays: np.ndarray) -> Path:
    """``np.savez_compressed`` to ``path`` atomically."""
    return _replace(Path(path), lambda fh: np.savez_compressed(fh, **arrays))


def _reason(error: OSError) -> str:
    """An OSError in a few words: its strerror, else its message's first line (ffmpeg's run on)."""
    text = (error.strerror or str(error)).strip()
    return text.splitlines()[0] if text else type(error).__name__


def _output_error(path: Path, option: str | None, error: OSError) -> InputError:
    where = f"{option}: " if option else ""
    return InputError(f"{where}{str(path)!r}: cannot write ({_reason(error)})")


@contextmanager
def atomic_output(path: str | os.PathLike, option: str | None = None) -> Iterator[Path]:
    """A temporary file name beside ``path``, with its suffix, for a writer that wants a name (ffmpeg,
    matplotlib): renamed over ``path`` when the block ends, removed when it raises.

    ``path`` is never touched until the new file is complete, and a failed write leaves nothing
    behind. An ``OSError`` becomes an :class:`InputError` naming ``option`` and ``path``.
    """
    path = Path(path)
    try:
        fd, tmp = _temp_beside(path, path.suffix or ".tmp")
    except OSError as e:
        raise _output_error(path, option, e) from None
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException as e:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(e, OSError):
            raise _output_error(path, option, e) from None
        raise


def same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one file (resolved, or a hard link; ``False`` when unreadable)."""
    try:
        if a.resolve() == b.resolve():
            return True
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except (OSError, RuntimeError):  # a symlink loop, an unreadable folder
        return False


def check_output(
    path: str | os.PathLike | None,
    option: str,
    suffixes: str | Sequence[str],
    protected: Mapping[str | os.PathLike, str] | None = None,
    pending: Sequence[str | os.PathLike] = (),
) -> Path:
    """The output file ``path`` of the command-line ``option``, checked before anything runs.

    Refused with an :class:`InputError` naming ``option`` and ``path``: an empty name, a folder,
    one of ``protected`` (``{path: what it is}``: the inputs, the run folder's files, the
    command's other outputs; the same file by any name or link), a suffix not in ``suffixes``,
    a folder that does not exist (unless it is in ``pending``, the folders the command creates)
    or takes no new file (read-only, full of inodes, not ours).
    """
    wanted = (suffixes,) if isinstance(suffixes, str) else tuple(suffixes)
    kind = " or ".join([", ".join(wanted[:-1]), wanted[-1]] if len(wanted) > 1 else wanted)
    if path is None or not str(path).strip():
        raise InputError(f"{option}: expected a {kind} file, got {str(path or '')!r}")
    p = Path(path)
    try:
        is_dir = p.is_dir()
    except OSError as e:  # a name too long
        raise InputError(f"{option}: cannot use {str(p)!r} ({_reason(e)})") from None
    if is_dir:
        raise InputError(f"{option}: {str(p)!r} is a folder; expected a {kind} file")
    for other, what in (protected or {}).items():
        if same_file(p, Path(other)):
            raise InputError(f"{option}: {str(p)!r} would write over {what}; choose another file")
    if p.suffix.lower() not in wanted:
        raise InputError(f"{option}: expected a {kind} file, got {str(p)!r}")
    folder = p.parent
    if any(same_file(folder, Path(x)) for x in pending):
        return p  # the command makes that folder (and checks it) before it writes there
    if not folder.exists():
        raise InputError(f"{option}: folder {str(folder)!r} does not exist")
    if not folder.is_dir():
        raise InputError(f"{option}: {str(folder)!r} is not a folder")
    try:
        fd, tmp = _temp_beside(p)
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        raise InputError(f"{option}: cannot write to {str(folder)!r} ({_reason(e)})") from None
    return p


def ensure_writable_dir(path: str | os.PathLike, option: str = "--out") -> Path:
    """Create ``path`` if needed and check a file can be written there, else ``ValueError``."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=p):
            pass
    except OSError as e:
        raise InputError(f"{option}: cannot write to {str(p)!r} ({e.strerror or e})") from None
    return p


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, (np.integer, int)):
        return int(v)
    if isinstance(v, (np.floating, float)):
        return float(v) if np.isfinite(v) else None
    return v


def to_json(obj, indent: int | None = 1) -> str:
    """Strict JSON: numpy values become Python ones, NaN and ±inf become ``null``."""
    return json.dumps(_jsonable(obj), indent=indent, allow_nan=False)


def atomic_write_json(path: str | os.PathLike, obj) -> Path:
    return atomic_write_text(path, to_json(obj) + "\n")


def peak_rss_mb() -> float:
    """This process's peak resident memory [MB]: Linux's ``VmHWM``, its own; ``ru_maxrss``
    (elsewhere) also keeps the peak of the process that forked it, and is in bytes on macOS."""
    try:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmHWM")) / 1024.0
    except (OSError, StopIteration):
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak / 2**20 if sys.platform == "darwin" else peak / 1024.0
