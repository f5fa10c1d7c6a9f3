"""Rows saved for the docs' tables (``docs/data/``): a sweep's journal cut to the columns its
tables need, one JSON object per line, sorted by method and seed, and read back. A test can
then regenerate a table from them, and rerun some of them, without the sweep."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from mjlos.io import atomic_write_text, to_json

__all__ = ["keep_rows", "paired_table", "read_rows", "summary_table"]


def keep_rows(journal: str | Path, out: str | Path, columns: Sequence[str]) -> int:
    """The ``columns`` of a sweep journal's (``results.jsonl``) finished rows into ``out``
    (JSON Lines; a missing column is null); returns the number of rows."""
    rows = []
    for line in Path(journal).read_text().splitlines():
        r = json.loads(line)
        if "error" not in r:
            rows.append({k: r.get(k) for k in columns})
    rows.sort(key=lambda r: (r["method"], r["seed"]))
    atomic_write_text(out, "".join(to_json(r, indent=None) + "\n" for r in rows))
    return len(rows)


def read_rows(path: str | Path) -> dict:
    """``{(method, seed): row}`` of a file :func:`keep_rows` wrote."""
    rows = (json.loads(line) for line in Path(path).read_text().splitlines() if line)
    return {(r["method"], r["seed"]): r for r in rows}


def summary_table(rows: dict, sweep, columns: Sequence[str]) -> str:
    """The per-method table of ``mjlos compare``'s summary of saved ``rows`` (:func:`read_rows`)
    for ``sweep`` (a :class:`~mjlos.experiments.compare.Sweep`), the ``columns`` shown: the
    table docs/compare.md prints for that sweep."""
    from mjlos.experiments.compare import summarize, summary_markdown

    return _table(summary_markdown(summarize(list(rows.values()), sweep), 0, columns), "runs")


def paired_table(rows: dict, sweep, columns: Sequence[str]) -> str:
    """The paired-differences table of the same summary as :func:`summary_table`."""
    from mjlos.experiments.compare import summarize, summary_markdown

    return _table(summary_markdown(summarize(list(rows.values()), sweep), 0, columns), "pairs")


def _table(markdown: str, second: str) -> str:
    """The table of ``markdown`` whose header starts ``| method | <second> |``."""
    lines = markdown.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f"| method | {second} |"))
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return "\n".join(lines[start:end])
