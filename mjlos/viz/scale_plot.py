"""docs/img/scale.png: what a world's size costs, before and after issue 17 (docs/scale.md).

``python -m mjlos.viz.scale_plot [DATA.json [OUT.png]]`` draws the curves measured into
``docs/data/scale.json`` (its ``"before"`` and ``"after"``: ``python tools/scale_curve.py`` on
each checkout; its ``"local"``: ``mjlos bench --scale --json``'s rows): the step's median and
``sample_world``'s time against the number of cylinders, on log axes.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from matplotlib.figure import Figure

__all__ = ["render"]

_STYLE = {
    "before": ("before (29905e4): every cylinder", "#c0392b", "o"),
    "after": ("after: every cylinder (exact)", "#2471a3", "s"),
    "local": ("after: local_range 60 m", "#229954", "^"),
}


_SAMPLE_NOTE = {"local": " (mjlos bench --scale)"}


def render(data: dict, path: str | Path) -> Path:
    """Two panels (step µs, sampling ms, both against N) from ``data``; returns ``path``."""
    fig = Figure(figsize=(10.0, 4.0), dpi=110)
    ax_step, ax_sample = fig.subplots(1, 2)
    for key, (label, colour, marker) in _STYLE.items():
        rows = data.get(key) or []
        field = "local_step_us" if key == "local" else "step_us"
        steps = [(r["n"], r[field]) for r in rows if r.get(field) is not None]
        if steps:
            ax_step.plot(*zip(*steps), marker=marker, color=colour, label=label)
        if rows:
            ax_sample.plot([r["n"] for r in rows], [r["sample_ms"] for r in rows], marker=marker,
                           color=colour, label=label.split(":")[0] + _SAMPLE_NOTE.get(key, ""))  # fmt: skip
    ax_step.set(xscale="log", yscale="log", xlabel="cylinders N (the dense density)",
                ylabel="Controller.step median [µs]", title="a control step")  # fmt: skip
    ax_sample.set(xscale="log", yscale="log", xlabel="cylinders N",
                  ylabel="sample_world [ms]", title="drawing the world")  # fmt: skip
    for ax, where in ((ax_step, "upper left"), (ax_sample, "upper left")):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc=where)
    fig.suptitle(data.get("machine", ""), fontsize=7)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    return path


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    src = Path(argv[0] if argv else "docs/data/scale.json")
    out = Path(argv[1] if len(argv) > 1 else "docs/img/scale.png")
    print(f"wrote {render(json.loads(src.read_text(encoding='utf-8')), out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
