"""The link between :class:`~mjlos.tasks.vector.WorkerVectorEnv` and one of its worker processes.

A step's command and answer each travel as arrays in a block of shared memory that both processes
map, announced by a semaphore. Only what a block cannot hold goes through the pipe, pickled: a
layout that changed, object arrays other than enums, any other value, and more bytes than the
block has. Measured on 2 shared cores (AMD EPYC, a Linux VM): a pipe's ``send`` of a small
message cost the sender 22–31 µs and its ``recv`` 8–12 µs; pickling the answer of 16 kinematic
copies cost the worker 73 µs and unpickling it the main process 51 µs. A semaphore's release
cost 4 µs where it wakes a sleeping process, 0.1–0.3 µs where the other side spins.

Each side waits by spinning up to ``spin_s``, then sleeps on the semaphore (checking every tenth
of a second that the other side lives). :class:`~mjlos.tasks.vector.WorkerVectorEnv` spins
``vector.SPIN_S`` (0.5 ms) by default: with the packed steps, whose shares take about 1 ms
kinematic, it gained 5–7 % over not spinning, in rotated blocks (an earlier measurement, with
shares twice as long, found 0.2 ms −2 to +3 % and 1 ms −1 to −21 %).

On the main process's side (``hold_sigint=True``, with :data:`SIGINT_HOLD` installed) a Ctrl-C
in the main thread is held back while a message is announced and sent, and from the moment one
is taken until it is read, then raised: so :attr:`Link.unanswered` always counts the messages
announced and not answered, and an interrupted call leaves no message half sent or half read.
A Ctrl-C during a wait is raised within a tenth of a second, with nothing taken.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import signal
import threading
import time
from enum import IntEnum

import gymnasium
import numpy as np

IN_BLOCK, IN_PIPE = 0, 1  # where a message's payload is: the value of its slot in ``ctl``
ALIGN = 64  # bytes: each array of a block starts on a cache line
POLL_S = 0.1  # s: how often a sleeping side checks the other's life (and a held Ctrl-C)


class WorkerGone(Exception):
    """The other side of a link has died."""


class SigintHold:
    """A SIGINT handler in front of the one installed before it, which holds a Ctrl-C back while
    the main thread is inside a link's critical part (:meth:`enter` to :meth:`leave`) and passes
    it on at the end; elsewhere it passes it on at once. A signal mask would not do: Python runs
    its handlers in the main thread whichever thread the signal reached. Installed by the first
    :meth:`install` (from the main thread, over a Python handler: Python's own raises
    KeyboardInterrupt), taken out by the last :meth:`uninstall` if still in place."""

    def __init__(self) -> None:
        self.depth = 0
        self.held: tuple | None = None  # (signum, frame) of a Ctrl-C held back
        self._before = None
        self._users = 0

    def install(self) -> bool:
        """Put this handler in place (or count one more user); whether it is."""
        if threading.current_thread() is not threading.main_thread():
            return False
        current = signal.getsignal(signal.SIGINT)
        if current != self._handle:
            if not callable(current):  # ignored, the default action, or set from C: left alone
                return False
            self._before, self._users = current, 0
            signal.signal(signal.SIGINT, self._handle)
        self._users += 1
        return True

    def uninstall(self) -> None:
        """One user fewer; the handler before put back after the last, if this one is still in
        place."""
        self._users -= 1
        if (
            self._users == 0
            and threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) == self._handle
        ):
            signal.signal(signal.SIGINT, self._before)

    def enter(self) -> bool:
        """Begin a critical part (only the main thread's count): whether it was entered."""
        if threading.get_ident() != _MAIN:
            return False
        self.depth += 1
        return True

    def leave(self) -> None:
        self.depth -= 1
        if self.depth == 0 and self.held is not None:
            self.let()

    def let(self) -> None:
        """Pass a held Ctrl-C on now (Python's handler raises KeyboardInterrupt here)."""
        held, self.held = self.held, None
        if held is not None:
            self._before(*held)

    @contextlib.contextmanager
    def held_back(self):
        """A block in which a Ctrl-C (in the main thread) is held back, then raised at its end.
        Processes forked inside inherit the handler with the Ctrl-C held, so one sent to the
        whole process group never raises in them before they set their own (nor inside the
        parent's at-fork hooks, where CPython would swallow the KeyboardInterrupt)."""
        installed = self.install()
        entered = installed and self.enter()
        try:
            yield
        finally:
            if installed:
                self.uninstall()  # the handler before is kept: leave() passes a held one on
            if entered:
                self.leave()

    def _handle(self, signum, frame) -> None:
        if self.depth:
            self.held = (signum, frame)
        else:
            self._before(signum, frame)


_MAIN = threading.main_thread().ident
SIGINT_HOLD = SigintHold()


def ignore_sigint() -> None:
    """In a helper process: ignore SIGINT, which a terminal's Ctrl-C sends to the whole process
    group; the main process handles it and ends its helpers (a no-op in the main process)."""
    import multiprocessing as mp

    if mp.parent_process() is not None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


class SharedBlock:
    """A tuple of values in a block of shared memory: each array (and each array in a dict, one
    level down) at a place of its own, laid out anew only when the keys, dtypes or shapes change;
    an object array of one ``IntEnum`` type is stored as its integer values."""

    def __init__(self, raw) -> None:
        self._bytes = np.frombuffer(raw, dtype=np.uint8)
        self._layout = None
        self._slots: list[tuple] = []  # per leaf of the layout: (spec, its view or None)

    def message(self, value: tuple) -> tuple:
        """Write ``value``'s arrays into the block: ``("block", layout or None if unchanged, the
        values it does not hold)``, or ``("whole", value)`` where they do not fit."""
        layout, leaves = _layout(value)
        new = None
        if layout != self._layout:
            slots = self._place(layout)
            if slots is None:
                self._layout = None
                return "whole", value
            self._layout, self._slots, new = layout, slots, layout
        rest = []
        for leaf, (_, view) in zip(leaves, self._slots):
            if view is None:
                rest.append(leaf)
            else:
                view[...] = leaf
        return "block", new, rest

    def forget(self) -> None:
        """Send the next message's layout whatever it is (the reader missed the last one)."""
        self._layout = None

    def read(self, layout, rest: list) -> tuple:
        """The value of a ``("block", layout, rest)`` message, its arrays views of the block
        (valid until the other side writes again)."""
        if layout is not None:
            self._layout, self._slots = layout, self._place(layout)
        rest = iter(rest)
        leaves = []
        for spec, view in self._slots:
            if view is None:
                leaves.append(next(rest))
            elif isinstance(spec[0], type):  # an IntEnum's values
                leaves.append(_enums(spec[0], view))
            else:
                leaves.append(view)
        return _unflatten(self._layout, leaves)

    def _place(self, layout) -> list[tuple] | None:
        """``layout``'s leaves with their views of the block, one after another (None for a
        leaf that is pickled); None if they do not fit."""
        slots, at = [], 0
        for spec in _specs(layout):
            if spec is None:
                slots.append((None, None))
                continue
            dtype = np.dtype(np.int64) if isinstance(spec[0], type) else np.dtype(spec[0])
            size = dtype.itemsize * int(np.prod(spec[1], dtype=np.int64))
            if at + size > self._bytes.size:
                return None
            slots.append((spec, self._bytes[at : at + size].view(dtype).reshape(spec[1])))
            at += -(-size // ALIGN) * ALIGN
        return slots


def _spec(value) -> tuple | None:
    """A value's place in a block, ``(dtype or IntEnum type, shape)``, or None: pickled."""
    if type(value) is not np.ndarray:
        return None
    if not value.dtype.hasobject:
        return value.dtype.str, value.shape
    kinds = set(map(type, value.flat))
    if len(kinds) == 1:
        kind = kinds.pop()
        if issubclass(kind, IntEnum):
            return kind, value.shape
    return None


def _enums(kind: type, codes: np.ndarray) -> np.ndarray:
    """The object array of ``kind``'s members with values ``codes``."""
    members = kind._value2member_map_
    out = np.empty(codes.shape, dtype=object)
    out.reshape(-1)[:] = [members[c] for c in codes.reshape(-1).tolist()]
    return out


def _layout(value: tuple) -> tuple[tuple, list]:
    """``value``'s structure (per part: a dict's keys and specs, else ``("array", spec)``) and
    its leaves in order."""
    layout, leaves = [], []
    for part in value:
        if isinstance(part, dict):
            layout.append(("dict", tuple((k, _spec(v)) for k, v in part.items())))
            leaves.extend(part.values())
        else:
            layout.append(("array", _spec(part)))
            leaves.append(part)
    return tuple(layout), leaves


def _specs(layout: tuple):
    for kind, part in layout:
        if kind == "array":
            yield part
        else:
            yield from (spec for _, spec in part)


def _unflatten(layout: tuple, leaves: list) -> tuple:
    out, it = [], iter(leaves)
    for kind, part in layout:
        out.append(next(it) if kind == "array" else {k: next(it) for k, _ in part})
    return tuple(out)


def block_bytes(space: gymnasium.Space, n: int, extra: int) -> int:
    """A block for ``n`` values of ``space`` (twice their Box arrays' bytes), 1 KiB more per
    value and ``extra`` bytes."""

    def size(s) -> int:
        if isinstance(s, gymnasium.spaces.Dict):
            return sum(size(v) for v in s.values())
        if isinstance(s, gymnasium.spaces.Box):
            return int(np.prod(s.shape)) * s.dtype.itemsize + ALIGN
        return 0

    return int(n * (2 * size(space) + 1024) + extra)


class Link:
    """One side of a link: it puts messages into ``out`` (a block, a semaphore, a slot of
    ``ctl``) and gets them from ``into``; the pipe ``conn`` carries what a block cannot hold. A
    message is a header (a short string) and a tuple; one with the usual header (``usual``: this
    side's, the other's) whose arrays the block holds, in the layout it already has, is only the
    semaphore."""

    def __init__(self, conn, ctl, out: tuple, into: tuple, usual: tuple[str, str],
                 spin_s: float, alive, hold_sigint: bool = False) -> None:  # fmt: skip
        self._conn, self._ctl, self._usual, self._spin_s, self._alive = (
            conn, ctl, usual, spin_s, alive
        )  # fmt: skip
        (raw_out, self._sem_out, self._slot_out), (raw_in, self._sem_in, self._slot_in) = out, into
        self._out, self._in = SharedBlock(raw_out), SharedBlock(raw_in)
        self._hold = hold_sigint
        self.unanswered = 0  # messages put less messages got: on the main side, answers owed

    def put(self, header: str, value: tuple) -> None:
        """Send a message; :class:`WorkerGone` if the other side has died."""
        announced = False
        try:
            msg = self._out.message(value) if header == self._usual[0] else ("whole", value)
            payload = None  # only the semaphore, unless the pipe must carry something
            if not (msg[0] == "block" and msg[1] is None and not msg[2]):
                # pickled before anything is announced: a value that cannot be pickled raises
                payload = pickle.dumps((header, msg), protocol=pickle.HIGHEST_PROTOCOL)
            held = self._hold_sigint()
            try:
                self._ctl[self._slot_out] = IN_BLOCK if payload is None else IN_PIPE
                # announced before the send: a message over the pipe's buffer is read while
                # it is written
                self._sem_out.release()
                announced = True
                self.unanswered += 1
                if payload is not None:
                    try:
                        self._conn.send_bytes(payload)
                    except OSError as e:  # BrokenPipeError: the other side has died
                        raise WorkerGone from e
            finally:
                self._let_sigint(held)
        except BaseException:
            if not announced:
                self._out.forget()  # the other side never saw this layout
            raise

    def get(self, timeout: float | None = None) -> tuple[str, tuple]:
        """The next message's header and value (its arrays views of the block, until the next
        ``put``); :class:`WorkerGone` if the other side died first, ``TimeoutError`` if none
        came within ``timeout`` seconds (None: no limit)."""
        held = self._hold_sigint()
        try:
            self._take(None if timeout is None else time.perf_counter() + timeout)
            self.unanswered -= 1
            if self._ctl[self._slot_in] == IN_BLOCK:
                return self._usual[1], self._in.read(None, [])
            try:
                header, msg = pickle.loads(self._conn.recv_bytes())
            except (EOFError, OSError) as e:
                raise WorkerGone from e
            return header, self._in.read(*msg[1:]) if msg[0] == "block" else msg[1]
        finally:
            self._let_sigint(held)

    def _take(self, deadline: float | None) -> None:
        sem = self._sem_in
        if sem.acquire(False):
            return
        end = time.perf_counter() + self._spin_s
        while time.perf_counter() < end:
            if sem.acquire(False):
                return
        while not sem.acquire(timeout=POLL_S):
            if not self._alive():
                raise WorkerGone
            if deadline is not None and time.perf_counter() > deadline:
                raise TimeoutError("no message from the other side of the link in time")
            if self._hold:  # a Ctrl-C held back: passed on now, with nothing taken
                SIGINT_HOLD.let()

    def _hold_sigint(self) -> bool:
        """Hold a Ctrl-C back (whether it is, to give :meth:`_let_sigint`)."""
        return self._hold and SIGINT_HOLD.enter()

    def _let_sigint(self, held: bool) -> None:
        """Pass on a Ctrl-C held back since :meth:`_hold_sigint`."""
        if held:
            SIGINT_HOLD.leave()


def parent_alive(parent: int):
    """A worker's ``alive``: its parent is still the process that started it."""
    return lambda: os.getppid() == parent
