"""``mjlos spread``: in how many source files each :class:`ControllerConfig` field's name is written.

A file counts for a field when its code names it as an attribute (``cfg.lead``), a keyword
(``lead=``), a class-level declaration (``lead: float = ...``) or a string that is exactly the
name (a key: ``r["lead"]``, ``getattr(c, "lead")``, a dtype entry). The source files are those
under ``mjlos/``, ``baselines/``, ``tasks/`` and ``tools/`` (not tests, not docs). A setting
declared once and used once has a spread of 2; the bar (issue 18) is a median of at most 2.
"""

from __future__ import annotations

import argparse
import ast
import json
import statistics
from dataclasses import fields
from pathlib import Path

from mjlos.core.config import ControllerConfig
from mjlos.errors import InputError

SOURCES = ("mjlos", "baselines", "tasks", "tools")
ROOT = Path(__file__).resolve().parents[1]


def written_names(tree: ast.AST) -> set[str]:
    """Every name ``tree`` writes as an attribute, a keyword, a class-level declaration or a
    whole string."""
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute):
            out.add(node.attr)
        elif isinstance(node, ast.keyword) and node.arg:
            out.add(node.arg)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            out.add(node.value)
        elif isinstance(node, ast.ClassDef):
            out.update(
                s.target.id
                for s in node.body
                if isinstance(s, ast.AnnAssign) and isinstance(s.target, ast.Name)
            )
    return out


def spread(root: Path = ROOT, names: list[str] | None = None) -> dict[str, list[str]]:
    """``{field: [source files writing its name]}`` for the fields ``names`` (default: every
    :class:`ControllerConfig` field), paths relative to ``root``."""
    names = names if names is not None else [f.name for f in fields(ControllerConfig)]
    files = sorted(p for d in SOURCES for p in (root / d).rglob("*.py"))
    found: dict[str, list[str]] = {n: [] for n in names}
    for path in files:
        written = written_names(ast.parse(path.read_text(), str(path)))
        for n in names:
            if n in written:
                found[n].append(str(path.relative_to(root)))
    return found


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="mjlos spread", description=__doc__.split("\n\n")[0])
    p.add_argument("--root", default=str(ROOT), help="the source tree (default: this checkout)")
    p.add_argument("--worst", type=int, default=10, help="how many fields to list (default 10)")
    p.add_argument("--json", action="store_true", help="print every field's files as JSON")
    args = p.parse_args(argv)
    if not (Path(args.root) / "mjlos").is_dir():
        raise InputError(f"--root: expected a checkout of mjlos (with mjlos/), got {args.root!r}")
    if not 0 <= args.worst <= 1000:
        raise InputError(f"--worst: expected an integer in [0, 1000], got {args.worst}")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    found = spread(Path(args.root))
    if args.json:
        print(json.dumps(found, indent=1))
        return 0
    counts = {n: len(v) for n, v in found.items()}
    print(
        f"{len(counts)} fields: median {statistics.median(counts.values()):g} source files, "
        f"mean {statistics.mean(counts.values()):.2f}, max {max(counts.values())}"
    )
    for n in sorted(counts, key=lambda n: (-counts[n], n))[: args.worst]:
        print(f"  {n:<18} {counts[n]:>3}  {' '.join(found[n])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
