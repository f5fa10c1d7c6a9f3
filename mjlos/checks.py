"""One rule per quantity: the range of each setting that several entry points take, written once.

Every entry point (the command line, :class:`~mjlos.experiments.study.RunOptions`,
:func:`~mjlos.experiments.episode.run_episode`, :func:`~mjlos.core.world.sample_world`, the scenario loader, the
dm_control tasks, the Gymnasium view) checks a seed, ``max_steps``, ``goal_tol`` or the noise
with the function here, so a value is accepted everywhere or nowhere. Each returns the value as
a plain ``int`` or ``float`` and raises :class:`~mjlos.errors.InputError` naming ``field``, the
value and the range. An integer is any integral type (``int``, numpy's integers: whatever
``operator.index`` takes) but ``bool``; a number any real but ``bool``. Text that should be an
integer is read from ASCII digits only (``int`` would also take "٣", "1_000" or "+5").

| quantity | rule |
|---|---|
| world seed | integer in [0, :data:`MAX_SEED`] = [0, 2⁶³ − 1] (a scenario file stores it as int64) |
| task seed | integer in [0, :data:`MAX_TASK_SEED`] = [0, 2³² − 1] (the task's numpy ``RandomState``) |
| ``max_steps`` | integer in [1, :data:`MAX_STEPS`]: an episode takes at least one control step |
| ``goal_tol`` | number in (0, :data:`MAX_GOAL_TOL`) m |
| noise | localisation std per axis, number in [0, :data:`MAX_NOISE`) m |
"""

from __future__ import annotations

import math
import numbers
import operator

from mjlos.errors import InputError

__all__ = [
    "MAX_GOAL_TOL",
    "MAX_NOISE",
    "MAX_SEED",
    "MAX_STEPS",
    "MAX_TASK_SEED",
    "ascii_int",
    "goal_tol",
    "integer",
    "max_steps",
    "noise",
    "task_seed",
    "world_seed",
]

MAX_SEED = 2**63 - 1  # world seeds
MAX_TASK_SEED = 2**32 - 1  # the dm_control task's numpy RandomState takes [0, 2**32)
# an episode's rows are allocated up front, ≈ 0.7 kB a step (diagnostics and positions):
# ≈ 0.7 GB at the limit; Section 3.3's episodes take 4000
MAX_STEPS = 1_000_000
MAX_GOAL_TOL = 1000.0  # m
MAX_NOISE = 100.0  # m, std per axis


def integer(value, field: str, lo: int, hi: int, range_text: str | None = None) -> int:
    """``value`` as an ``int`` in ``[lo, hi]`` (any integral type but ``bool``)."""
    expected = range_text or f"[{lo}, {hi}]"
    if isinstance(value, bool):
        raise InputError(f"{field}: expected an integer in {expected}, got {value!r}")
    try:
        i = operator.index(value)
    except TypeError:
        raise InputError(f"{field}: expected an integer in {expected}, got {value!r}") from None
    if not lo <= i <= hi:
        raise InputError(f"{field}: expected an integer in {expected}, got {value!r}")
    return int(i)


def _real(value, field: str, ok, expected: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(f"{field}: expected {expected}, got {value!r}")
    try:
        x = float(value)
    except (OverflowError, ValueError):
        x = math.nan
    if not ok(x):  # NaN fails every comparison
        raise InputError(f"{field}: expected {expected}, got {value!r}")
    return x


def world_seed(value, field: str = "seed") -> int:
    """A world's seed: an integer in [0, :data:`MAX_SEED`]."""
    return integer(value, field, 0, MAX_SEED)


def task_seed(value, field: str = "seed") -> int:
    """A dm_control task's or a Gymnasium reset's seed: an integer in [0, 2**32)."""
    return integer(value, field, 0, MAX_TASK_SEED, "[0, 2**32)")


def max_steps(value, field: str = "max_steps") -> int:
    """An episode's limit in control steps: an integer in [1, :data:`MAX_STEPS`]."""
    return integer(value, field, 1, MAX_STEPS)


def distance(value, field: str, limit: float = 1e3) -> float:
    """A distance [m]: a number in [0, ``limit``]."""
    return _real(value, field, lambda x: 0.0 <= x <= limit, f"a distance in [0, {limit:g}] m")


def goal_tol(value, field: str = "goal_tol") -> float:
    """How near both goals counts as reached [m]: a number in (0, :data:`MAX_GOAL_TOL`)."""
    return _real(
        value, field, lambda x: 0.0 < x < MAX_GOAL_TOL, f"a number in (0, {MAX_GOAL_TOL:g}) m"
    )


def noise(value, field: str = "noise") -> float:
    """Localisation noise, std per axis [m]: a number in [0, :data:`MAX_NOISE`)."""
    return _real(value, field, lambda x: 0.0 <= x < MAX_NOISE, f"a std in [0, {MAX_NOISE:g}) m")


def ascii_int(text: str, field: str) -> int:
    """The integer written in ``text``: ASCII digits, an optional leading ``-``, surrounding
    blanks; nothing else (no other scripts' digits, underscores or ``+``)."""
    s = text.strip() if isinstance(text, str) else ""
    digits = s[1:] if s.startswith("-") else s
    if not (digits.isascii() and digits.isdigit()):
        raise InputError(f"{field}: expected an integer in ASCII digits, got {text!r}")
    if len(digits) > 100:
        raise InputError(f"{field}: expected an integer of at most 100 digits, got {len(digits)}")
    return int(s)
