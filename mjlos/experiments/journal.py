"""The one journal: an append-only JSON-lines file of finished runs, with one writer at a time.

``mjlos run --seeds … --out``, ``mjlos compare`` and ``mjlos soak`` keep their rows in a
:class:`Journal`. Opened, it holds an exclusive lock on the file, so a second writer is refused
in one line naming the folder; each row is appended, flushed and synced at once, so an
interruption keeps every finished row; a line cut short by an interruption is closed before the
next row, and a reader skips it. Nothing is written to the file until a row is.

A folder's *record* (``study.json``, ``sweep.json``; :func:`folder_record`: its format, the
options its rows share, the scenario) says what its rows were made with: :func:`check_record`
reads it and refuses a rerun with others, naming the :func:`differences` (:func:`describe`);
:func:`vouches` says whether it is the whole of a rerun's record; :func:`row_problem` checks
each row against it and against the keys recomputed from the row's own seed and method;
:func:`warn_dropped` reports the rows left out, in one warning line. :func:`resume` and
:func:`rows_checked` put these together in the one order a study and a sweep both follow.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
from collections.abc import Callable, Collection, Iterator
from pathlib import Path

from mjlos.errors import InputError
from mjlos.io import atomic_write_json, to_json, write_error

__all__ = [
    "ABSENT",
    "NOW",
    "THERE_NOW",
    "Journal",
    "check_record",
    "describe",
    "differences",
    "flat_keys",
    "folder_record",
    "parse_lines",
    "read_lines",
    "read_record",
    "resume",
    "row_problem",
    "rows_checked",
    "up_to_date",
    "vouches",
    "warn_dropped",
]

log = logging.getLogger(__name__)

ABSENT = "(absent)"  # a record's value where it has none
# How a difference reads: a study's refusal, a sweep's (tests and users' scripts read both).
THERE_NOW = "{key} {there!r} there, {now!r} now"
NOW = "{key}={there!r} (now {now!r})"
# Older record formats: format -> (today's format, the scenario fields it kept at the top level)
LEGACY = {"mjlos.compare/1": ("mjlos.sweep/2", ("preset", "kind", "mission"))}
SHOWN = 3  # dropped rows whose reason one warning line names


class Journal:
    """``path`` opened for appending rows, locked against every other writer (``who`` names the
    kind of writer in the refusal: "study", "sweep", "soak"). Use it as a context manager. The
    file is opened once; :meth:`lines` reads it once, through that handle."""

    def __init__(self, path: str | os.PathLike, who: str):
        self.path = Path(path)
        self.who = who
        self._fh = None
        self._open_line: bool | None = None  # the file ends in a line cut short (None: unknown)

    def __enter__(self) -> Journal:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> Journal:
        """Open (creating an empty file if there is none) and lock; refused while another
        writer holds the lock."""
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o666)
        except IsADirectoryError:
            raise InputError(f"{self.path}: expected a results file, found a directory") from None
        except OSError as e:
            raise write_error(self.path, e) from None
        self._fh = os.fdopen(fd, "r+b")
        try:
            self._lock()
        except BaseException:
            self.close()
            raise
        return self

    def _lock(self) -> None:
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock
            return
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise InputError(
                f"--out {self.path.parent}: another {self.who} is writing to its {self.path.name}; "
                "wait for it or use another --out folder"
            ) from None

    def lines(self) -> Iterator[tuple[int, object]]:
        """The journal's lines, as :func:`parse_lines` gives them, read through the open file."""
        if self._fh is None:
            raise RuntimeError(f"{self.path}: the journal is not open")
        try:
            self._fh.seek(0)
            data = self._fh.read()
        except OSError as e:
            raise InputError(f"{self.path}: cannot read ({e.strerror})") from None
        self._open_line = bool(data) and not data.endswith(b"\n")
        return parse_lines(data)

    def append(self, row: dict) -> None:
        """Write ``row`` as one line, flushed and synced to disk before this returns."""
        if self._fh is None:
            raise RuntimeError(f"{self.path}: the journal is not open")
        try:
            if self._open_line is None:
                self._open_line = self._ends_open()
            if self._open_line:
                self._fh.write(b"\n")  # a line cut short by an interruption
            self._fh.write((to_json(row, indent=None) + "\n").encode())
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._open_line = False
        except OSError as e:
            raise write_error(self.path, e) from None

    def _ends_open(self) -> bool:
        """Whether the file's last byte (read through the open handle) ends no line."""
        size = os.fstat(self._fh.fileno()).st_size
        if not size:
            return False
        self._fh.seek(size - 1)
        return self._fh.read(1) != b"\n"

    def close(self) -> None:
        if self._fh is not None:
            try:
                self._fh.close()  # releases the lock
            except OSError:
                pass  # the write that failed has been reported
            self._fh = None


def read_lines(path: str | os.PathLike) -> Iterator[tuple[int, object]]:
    """``(line number, value)`` for each non-blank line of a journal (:func:`parse_lines`)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except IsADirectoryError:
        raise InputError(f"{path}: expected a results file, found a directory") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from None
    return parse_lines(data)


def parse_lines(data: bytes) -> Iterator[tuple[int, object]]:
    """``(line number, value)`` for each non-blank line of a journal's bytes; the value is
    ``None`` where the line is not JSON (cut short by an interruption, or damaged)."""
    for number, raw in enumerate(data.split(b"\n"), 1):
        if not raw.strip():
            continue
        try:
            yield number, json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
            yield number, None


def flat_keys(d: dict, prefix: str = "") -> dict:
    """A nested dict as one level, keys joined by dots (``{"config": {"lead": 10}}`` ->
    ``{"config.lead": 10}``)."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flat_keys(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def differences(have: dict, want: dict) -> list[tuple[str, object, object]]:
    """``(key, value there, value now)`` for every flattened key where two records differ,
    sorted; :data:`ABSENT` where one of them has no value."""
    a, b = flat_keys(have), flat_keys(want)
    keys = sorted(set(a) | set(b))
    return [
        (k, a.get(k, ABSENT), b.get(k, ABSENT))
        for k in keys
        if a.get(k, ABSENT) != b.get(k, ABSENT)
    ]


def read_record(path: Path, what: str) -> dict | None:
    """The JSON object in ``path``, ``None`` if there is no such file; an :class:`InputError`
    (``what`` names the record) if it is not one."""
    try:
        have = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as e:
        reason = e.strerror if isinstance(e, OSError) else "not JSON"
        raise InputError(
            f"{path}: not a {what} ({reason}); remove it or use another --out folder"
        ) from None
    if not isinstance(have, dict):
        raise InputError(
            f"{path}: not a {what} (not a JSON object); remove it or use another --out folder"
        )
    return have


def folder_record(fmt: str, options: dict, scenario: dict | None = None) -> dict:
    """A folder's record: its format, the options every row shares and, where the caller knows
    it, the ``scenario`` its worlds are built from (besides each row's seed)."""
    rec = {"format": fmt, "options": options}
    if scenario is not None:
        rec["scenario"] = scenario
    return rec


def _as_current(have: dict) -> dict:
    """A record in today's layout: one of :data:`LEGACY` with its scenario's fields gathered."""
    fields = LEGACY.get(have.get("format"), (None, ()))[1]
    if not fields or "scenario" in have:
        return have
    rest = {k: v for k, v in have.items() if k not in fields}
    return {**rest, "scenario": {k: have[k] for k in fields if k in have}}


def check_record(
    path: Path, want: dict, what: str, refusal: Callable[[list], Exception]
) -> dict | None:
    """The folder record in ``path`` (:func:`folder_record`; an older layout brought up to
    date), ``None`` if there is none. Where it differs from ``want`` in its options, or in the
    scenario when both hold one, ``refusal(differences)`` is raised (:func:`differences` of
    the options and scenario merged, so the keys read ``max_steps``, ``config.lead``,
    ``mission.lead``)."""
    have = read_record(path, what)
    if have is None:
        return None
    have = _as_current(have)
    if not isinstance(have.get("options"), dict):
        raise InputError(
            f"{path}: not a {what} (no options); remove it or use another --out folder"
        )
    a, b = dict(have["options"]), dict(want["options"])
    if isinstance(have.get("scenario"), dict) and isinstance(want.get("scenario"), dict):
        a.update(have["scenario"])
        b.update(want["scenario"])
    diff = differences(a, b)
    if diff:
        raise refusal(diff)
    return have


def vouches(have: dict | None, want: dict) -> bool:
    """Whether a checked record ``have`` is the whole of ``want`` (its format, or a
    :data:`LEGACY` one of it, and the scenario where ``want`` has one): the folder's rows are
    then known to be ``want``'s."""
    if have is None:
        return False
    fmt = have.get("format")
    return LEGACY.get(fmt, (fmt,))[0] == want["format"] and (
        "scenario" not in want or isinstance(have.get("scenario"), dict)
    )


def up_to_date(have: dict | None, want: dict) -> bool:
    """Whether a checked record ``have`` need not be rewritten as ``want``: it
    :func:`vouches` for it in today's format."""
    return vouches(have, want) and have.get("format") == want["format"]


def describe(diff: list[tuple[str, object, object]], form: str = THERE_NOW,
             shown: int | None = None) -> str:  # fmt: skip
    """:func:`differences` as text, each in ``form`` (:data:`THERE_NOW` or :data:`NOW`), the
    first ``shown`` of them (default all) and how many more."""
    items = [form.format(key=k, there=a, now=b) for k, a, b in diff[:shown]]
    more = len(diff) - len(items)
    return ", ".join(items) + (f" and {more} more" if more > 0 else "")


def row_problem(
    row: dict,
    labels: dict,
    methods: Collection[str],
    keys: Callable[[int, str], tuple[str, str]],
) -> str | None:
    """Why ``row`` is not a row of its folder, or ``None``: a method not in ``methods``, a
    ``world_key`` or ``run_key`` other than ``keys(seed, method) -> (world_key, run_key)``
    recomputes from the row's own seed and method, or a label (``preset``, ``fidelity``, …) other
    than ``labels`` gives."""
    method, seed = row.get("method"), row.get("seed")
    if not isinstance(method, str) or method not in methods:
        return f"unknown method {method!r}"
    try:
        world, run = keys(seed, method)
    except InputError as e:
        return f"seed {seed!r} gives no world ({e})"
    if row.get("world_key") not in (None, world):
        return f"its world_key is not that of seed {seed} (edited?)"
    if row.get("run_key") != run:
        return f"its run_key is not that of seed {seed} and method {method!r} (edited?)"
    for name, want in labels.items():
        if name in row and row[name] != want:
            return f"{name} {row[name]!r}, expected {want!r}"
    return None


def warn_dropped(path: Path, reasons: list[str], again: tuple[str, str]) -> None:
    """One warning line: how many rows of ``path`` were dropped, the first reasons, and what
    happens to them (``again``: the phrase for one row and for many)."""
    if not reasons:
        return
    n = len(reasons)
    shown = "; ".join(reasons[:SHOWN]) + (f"; and {n - SHOWN} more" if n > SHOWN else "")
    log.warning("%s: %d row%s dropped (%s); %s", path, n, "" if n == 1 else "s", shown,
                again[0] if n == 1 else again[1])  # fmt: skip


@contextlib.contextmanager
def resume(
    journal: Path,
    who: str,
    record: Path,
    want: dict,
    check: Callable[[Path, dict], dict | None],
    read: Callable[[Journal, bool], object],
) -> Iterator[tuple[Journal, object]]:
    """The :class:`Journal` at ``journal`` opened to resume, with what ``read(journal,
    trusted)`` makes of its rows. ``check(record, want)`` (:func:`check_record`) runs before the
    journal is opened, so that a refusal touches nothing, and again once no other writer can
    change the folder; ``trusted`` is whether the record :func:`vouches` for the rows; then
    ``record`` is brought :func:`up_to_date` as ``want``."""
    check(record, want)
    with Journal(journal, who) as opened:
        have = check(record, want)
        held = read(opened, vouches(have, want))
        if not up_to_date(have, want):
            atomic_write_json(record, want)
        yield opened, held


def rows_checked(
    journal: Journal,
    parse: Callable[[object], tuple[dict | None, str | None]],
    labels: dict,
    methods: Collection[str],
    keys: Callable[[int, str], tuple[str, str]],
    refuse: Callable[[dict, str], Exception] | None,
    again: tuple[str, str],
) -> tuple[list[dict], int]:
    """``(rows, dropped)``: the rows of ``journal`` that are its folder's (``parse(value) ->
    (row, problem)``, then :func:`row_problem`), in order, and how many lines were not. Such a
    line is raised as ``refuse(row, problem)`` or, where ``refuse`` is None (the record vouches
    for the rows), dropped and reported in one :func:`warn_dropped` line (``again``)."""
    rows, dropped = [], []
    for number, value in journal.lines():
        row, problem = parse(value)
        if row is not None:
            problem = row_problem(row, labels, methods, keys)
            if problem and refuse is not None:
                raise refuse(row, problem)
        if problem:
            dropped.append(f"line {number}: {problem}")
        else:
            rows.append(row)
    warn_dropped(journal.path, dropped, again)
    return rows, len(dropped)
