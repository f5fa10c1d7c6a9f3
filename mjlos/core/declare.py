"""Settings declared once: a config dataclass's field carries its unit, range, source and group.

``dt: float = setting(0.1, "s", "> 0", "Table 3", "control period", group="fields")`` declares a
field and everything generated from it: its validation (:func:`validate`), its place in the
compiled record (:func:`record_dtype`, :func:`write_record`) and its row in the docs' parameter
table (:func:`parameter_table`). A field declared without :func:`setting` (a plain dataclass
default) is checked by its annotation only and compiled when it is a scalar.

The record: a ``float``, ``int`` or ``bool`` field travels as itself (``float | None``: ``None``
as ``inf``, so a limit that is off saturates at ``inf`` and changes nothing); a choice travels as
the boolean flags its ``compiled`` names (``{"printed_clearance": "printed"}``); a field whose
``compiled`` is text stays in Python, the text saying where it is read.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
import typing
from dataclasses import dataclass

import numpy as np

from mjlos.errors import InputError

__all__ = [
    "MAX_NUMBER",
    "Interval",
    "Items",
    "check_fields",
    "parameter_table",
    "record_dtype",
    "require",
    "setting",
    "validate",
    "write_record",
]

MAX_NUMBER = 1e9  # every real field lies within ±MAX_NUMBER (1e9 also stands for "never")

_KINDS = {"float": np.float64, "float | None": np.float64, "int": np.int64, "bool": np.bool_}
_INTERVAL = re.compile(r"^([\[(])\s*(\S+)\s*,\s*(\S+)\s*([\])])$")


@dataclass(frozen=True)
class Interval:
    """A range of numbers written as in the docs: ``"> 0"``, ``">= 0"``, ``"(0, 1000]"``."""

    text: str

    def __post_init__(self) -> None:
        self.bounds  # noqa: B018 (a malformed range fails where it is declared)

    @functools.cached_property
    def bounds(self) -> tuple[float, float, bool, bool]:
        """``(low, high, low_open, high_open)``."""
        t = self.text.strip()
        if t.startswith(">="):
            return float(t[2:]), math.inf, False, True
        if t.startswith(">"):
            return float(t[1:]), math.inf, True, True
        m = _INTERVAL.match(t)
        if m is None:
            raise ValueError(
                f"range: expected '> a', '>= a' or an interval like '(a, b]', got {t!r}"
            )
        return float(m[2]), float(m[3]), m[1] == "(", m[4] == ")"

    def __contains__(self, v) -> bool:
        lo, hi, lo_open, hi_open = self.bounds
        return (lo < v if lo_open else lo <= v) and (v < hi if hi_open else v <= hi)

    def describe(self, unit: str = "") -> str:
        """``"> 0"``, or ``"in (0, 1000] m"`` for a bounded range."""
        t = self.text.strip()
        return t if t.startswith(">") else f"in {t}" + (f" {unit}" if unit else "")


@functools.cache
def _interval(text: str) -> Interval:
    return Interval(text)


@dataclass(frozen=True)
class Items:
    """A tuple of ``length[0]`` to ``length[1]`` numbers, each in the range ``each`` (any finite
    number when None), strictly increasing when ``increasing``."""

    length: tuple[int, int]
    each: str | None = None
    increasing: bool = False

    def __contains__(self, v) -> bool:
        each = _interval(self.each) if self.each else None
        return (
            self.length[0] <= len(v) <= self.length[1]
            and (each is None or all(x in each for x in v))
            and (not self.increasing or all(a < b for a, b in zip(v, v[1:])))
        )

    def describe(self, unit: str = "") -> str:
        lo, hi = self.length
        n = str(lo) if lo == hi else f"{lo} to {hi}"
        each = f" {_interval(self.each).describe(unit)}" if self.each else ""
        return f"{n} {'increasing ' if self.increasing else ''}values{each}"


def setting(
    default,
    unit: str = "",
    rule: str | tuple[str, ...] | Items | None = None,
    source: str = "",
    doc: str = "",
    *,
    group: str,
    compiled: bool | str | dict[str, str] = True,
):
    """A dataclass field declared with its metadata: ``unit``; ``rule``, the values it takes (a
    range such as ``"> 0"`` or ``"[2, 10000]"``, a tuple of choices, or :class:`Items`); the
    ``source`` it comes from ("eq. 24", "Table 3", "spec §7.5"); ``doc``, what it means; its
    ``group``; and how it is ``compiled`` into the record (see the module docstring)."""
    if isinstance(rule, str):
        rule = _interval(rule)
    meta = dict(unit=unit, rule=rule, source=source, doc=doc, group=group, compiled=compiled)
    return dataclasses.field(default=default, metadata=meta)


def _meta(f: dataclasses.Field, key: str, fallback=None):
    return f.metadata.get(key, fallback)


@functools.cache
def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


# --- validation ---------------------------------------------------------------------------------
def _finite(x) -> bool:
    """A real number (not a bool) within ±:data:`MAX_NUMBER` (so NaN, ±inf, huge ints fail):
    beyond it products of gains and distances overflow and the step has no finite answer."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    return abs(x) <= MAX_NUMBER  # exact for ints; False for NaN


def check_fields(obj, choices: dict[str, tuple] | None = None) -> None:
    """Check every field of a config dataclass against its annotation; :class:`InputError` names
    the field, the value and what was expected. ``float`` fields take real numbers (not bools)
    within ±:data:`MAX_NUMBER`, ``int`` fields integers, ``bool`` fields ``True``/``False``, tuples
    such numbers; a field whose rule (or ``choices``) is a tuple of choices takes one of them."""
    cls = type(obj).__name__
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        hint = str(hints[f.name])
        where = f"{cls}.{f.name}"
        rule = (choices or {}).get(f.name, _meta(f, "rule"))
        if isinstance(rule, tuple):
            if v not in rule:
                raise InputError(f"{where}: expected one of {rule}, got {v!r}")
        elif hints[f.name] is bool:
            if not isinstance(v, bool):
                raise InputError(f"{where}: expected True or False, got {v!r}")
        elif hints[f.name] is int:
            if isinstance(v, bool) or not isinstance(v, int):
                raise InputError(f"{where}: expected an integer, got {v!r}")
        elif "tuple" in hint:
            if not isinstance(v, tuple) or not all(_finite(x) for x in v):
                raise InputError(
                    f"{where}: expected a tuple of finite numbers within ±{MAX_NUMBER:g}, got {v!r}"
                )
        elif "float" in hint:
            if v is None and "None" in hint:
                continue
            if not _finite(v):
                raise InputError(
                    f"{where}: expected a finite number within ±{MAX_NUMBER:g}, got {v!r}"
                )


def validate(obj) -> None:
    """:func:`check_fields`, then each field's declared range (None, an unset optional, passes):
    :class:`InputError` names the first field that fails, its value and the range."""
    check_fields(obj)
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):
        rule, v = _meta(f, "rule"), getattr(obj, f.name)
        if isinstance(rule, (Interval, Items)) and v is not None and v not in rule:
            noun = "an integer" if hints[f.name] is int else "a number"
            what = rule.describe(_meta(f, "unit", ""))
            what = what if isinstance(rule, Items) else f"{noun} {what}"
            raise InputError(f"{type(obj).__name__}.{f.name}: expected {what}, got {v!r}")


def require(obj, names: str, test, expected: str) -> None:
    """:class:`InputError` naming the first of ``names`` (fields of ``obj``, None skipped) whose
    value fails ``test`` (for configs whose fields are not declared with :func:`setting`)."""
    for name in names.split():
        v = getattr(obj, name)
        if v is not None and not test(v):
            raise InputError(f"{type(obj).__name__}.{name}: expected {expected}, got {v!r}")


# --- the compiled record ------------------------------------------------------------------------
def _type_name(f: dataclasses.Field) -> str:
    """The annotation as written (``"float | None"``), also without postponed annotations."""
    return f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))


def _entries(cls) -> list[tuple[str, str, object]]:
    """``(record field, config field, how)`` in declaration order; ``how`` is a numpy type (the
    value as is) or the choice a boolean flag tests for."""
    out = []
    for f in dataclasses.fields(cls):
        how, kind = _meta(f, "compiled", True), _type_name(f)
        if isinstance(how, dict):
            out += [(flag, f.name, value) for flag, value in how.items()]
        elif how is True and kind in _KINDS:
            out.append((f.name, f.name, _KINDS[kind]))
        elif how is True and f.metadata:
            raise TypeError(
                f"{cls.__name__}.{f.name}: a {kind} setting needs compiled= flags or the "
                "text saying where it is read instead"
            )
    return out


def record_dtype(cls, derived: tuple = ()) -> np.dtype:
    """The aligned record of config dataclass ``cls``: its compiled fields in declaration order
    (flags as bools), then the ``derived`` ``(name, type[, shape])`` entries its packer fills."""
    fields = [
        (name, np.bool_ if not isinstance(how, type) else how) for name, _, how in _entries(cls)
    ]
    return np.dtype(fields + list(derived), align=True)


def write_record(r: np.void, obj) -> None:
    """Write ``obj``'s compiled fields into the record ``r`` (of :func:`record_dtype`; the
    derived fields are the caller's to fill)."""
    for name, field, how in _entries(type(obj)):
        v = getattr(obj, field)
        r[name] = (v == how) if not isinstance(how, type) else (math.inf if v is None else v)


# --- the docs -----------------------------------------------------------------------------------
def _range_text(f: dataclasses.Field) -> str:
    rule = _meta(f, "rule")
    if isinstance(rule, tuple):
        return ", ".join(f"`{c}`" for c in rule)
    if isinstance(rule, Interval):
        return rule.text
    if isinstance(rule, Items):
        return rule.describe()
    return "True / False" if _type_name(f) == "bool" else ""


def _record_text(f: dataclasses.Field) -> str:
    how = _meta(f, "compiled", True)
    if isinstance(how, dict):
        return ", ".join(f"`{flag}` (= `{value}`)" for flag, value in how.items())
    if isinstance(how, str):
        return f"— ({how})"
    return "as is (None: inf)" if _type_name(f) == "float | None" else "as is"


def parameter_table(cls) -> str:
    """The declared fields of ``cls`` as a markdown table, grouped (groups in order of first
    appearance, fields in declaration order)."""
    fields = dataclasses.fields(cls)
    groups = list(dict.fromkeys(_meta(f, "group", "") for f in fields))
    head = "| group | field | default | unit | range | source | meaning | record |"
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for g in groups:
        for f in (f for f in fields if _meta(f, "group", "") == g):
            cells = (g, f"`{f.name}`", f"`{f.default!r}`", _meta(f, "unit", ""), _range_text(f),
                     _meta(f, "source", ""), _meta(f, "doc", ""), _record_text(f))  # fmt: skip
            lines.append("| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"
