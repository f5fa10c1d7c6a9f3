"""Atomic file output: write to a temporary file beside the target, then rename over it.

An interrupted run leaves either the previous file or the complete new one, never half of one.
A write the machine refuses (a full disk, a read-only folder) is an :class:`InputError` naming
the file, not a traceback.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from mjlos.errors import InputError

__all__ = [
    "atomic_savez",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "ensure_writable_dir",
    "to_json",
    "write_error",
]


def write_error(path: str | os.PathLike, error: OSError) -> InputError:
    """The one-line error for a failed write of ``path``."""
    return InputError(f"{os.fspath(path)}: cannot write ({error.strerror or error})")


def _replace(path: Path, write) -> Path:
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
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
