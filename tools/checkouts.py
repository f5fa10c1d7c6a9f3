"""Run one snippet of Python with mjlos imported from each of several checkouts, side by side.

The timing tools (``tools/sample_time.py``, ``tools/task_time.py``) time the same code on an older
checkout and this one: each checkout in a fresh process, the checkouts alternating within each
round, so that a machine that slows down moves them alike.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable, Sequence


def alternate(roots: Sequence[str], rounds: int, child: Callable[[str], str]) -> dict[str, list]:
    """For each checkout ``root``, the results of ``rounds`` runs of the code ``child(root)``, each
    in a fresh Python process (its last line of output, parsed as JSON), the checkouts taking
    turns. A run that fails ends the tool with the checkout and the run's last error line."""
    out = {r: [] for r in roots}
    for _ in range(rounds):
        for r in roots:
            res = subprocess.run([sys.executable, "-c", child(r)], capture_output=True, text=True)
            if res.returncode:
                sys.exit(f"{r}: {res.stderr.strip().splitlines()[-1]}")
            out[r].append(json.loads(res.stdout.strip().splitlines()[-1]))
    return out
