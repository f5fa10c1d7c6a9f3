"""The equal-scaffolding comparison of issue 21: each baseline bare and with the proposed method's
navigation stack (``*_nav``), the proposed method with and without it, on the hard set-ups.

:data:`SETUPS` are the sweeps (``mjlos compare`` runs them; docs/compare.md lists the
commands); :func:`mjlos.experiments.docdata.keep_rows` keeps the :data:`COLUMNS` the tables
need from a sweep's journal, and :func:`tables` writes docs/compare.md's tables from those rows,
with paired intervals (:mod:`mjlos.experiments.stats`). ``docs/data/scaffolding/`` holds the
rows the docs were made from; tests/test_compare.py regenerates the tables from them and reruns
some of them.
"""

from __future__ import annotations

from collections.abc import Iterable

from mjlos.experiments.stats import mean_ci, paired_mean_ci, paired_rate_ci

__all__ = ["COLUMNS", "PAIRS", "SETUPS", "tables"]

# (file stem, label, mjlos compare's options); seeds 0-19 unless the options say otherwise
SETUPS = (
    ("dense_fig8", "dense `fig8`, rollout, 0–19", {"mission": "fig8"}),
    ("dense_lead15", "dense `lead15`, rollout, 0–19", {"mission": "lead15"}),
    ("dense_forward", "dense `forward`, rollout, 0–19", {"mission": "forward"}),
    ("dense_sudden_occluder", "dense `forward` + sudden occluder, rollout, 0–19",
     {"mission": "forward", "kind": "sudden_occluder"}),
    ("dense_fig8_dynamic", "dense `fig8`, MuJoCo dynamic, 0–9",
     {"mission": "fig8", "fidelity": "dynamic", "seeds": tuple(range(10))}),
)  # fmt: skip
PAIRS = (("proposed_bare", "proposed"), ("apf", "apf_nav"), ("dwa", "dwa_nav"),
         ("vo", "vo_nav"), ("cbf", "cbf_nav"))  # fmt: skip
COLUMNS = ("method", "seed", "reached", "collisions", "los_fraction_exact", "lead_m_median",
           "steps", "run_key")  # fmt: skip


def _seeds(rs: dict, *methods: str) -> list[int]:
    return sorted(s for (m, s) in rs if m == methods[0] and all((x, s) in rs for x in methods))


def _star(iv) -> str:
    return "*" if iv.lo > 0 or iv.hi < 0 else ""


def _absolute(rs: dict, m: str) -> str:
    seeds = _seeds(rs, m)
    if not seeds:
        return "–"
    iv = mean_ci([100 * rs[(m, s)]["los_fraction_exact"] for s in seeds])
    lead = mean_ci([rs[(m, s)]["lead_m_median"] for s in seeds]).value
    ok = sum(rs[(m, s)]["reached"] for s in seeds)
    hit = sum(rs[(m, s)]["collisions"] > 0 for s in seeds)
    return (f"{iv.value:.1f} [{iv.lo:.1f}, {iv.hi:.1f}]; lead {lead:.1f} m; "
            f"{ok}/{len(seeds)} reached; {hit} collided")  # fmt: skip


def _paired(rs: dict, a: str, b: str, key: str, scale: float, digits: int) -> str:
    seeds = _seeds(rs, a, b)
    if not seeds:
        return "–"
    iv = paired_mean_ci([scale * rs[(b, s)][key] for s in seeds],
                        [scale * rs[(a, s)][key] for s in seeds])  # fmt: skip
    d = digits
    return f"{iv.value:+.{d}f} [{iv.lo:+.{d}f}, {iv.hi:+.{d}f}]{_star(iv)}"


def _rate(rs: dict, a: str, b: str) -> str:
    seeds = _seeds(rs, a, b)
    if not seeds:
        return "–"
    iv = paired_rate_ci([rs[(b, s)]["reached"] for s in seeds],
                        [rs[(a, s)]["reached"] for s in seeds])  # fmt: skip
    return f"{100 * iv.value:+.0f} pp [{100 * iv.lo:+.0f}, {100 * iv.hi:+.0f}]{_star(iv)}"


def _table(first: str, labels: Iterable[str], lines: Iterable[str]) -> str:
    labels = list(labels)
    head = f"| {first} | " + " | ".join(labels) + " |\n|---|" + "---|" * len(labels)
    return "\n".join([head, *lines])


def tables(data: dict) -> str:
    """docs/compare.md's scaffolding tables from ``{stem: rows}``
    (:func:`~mjlos.experiments.docdata.read_rows` of each of :data:`SETUPS`): each method's LOS,
    lead, goals and collisions, then what the stack buys (``+nav`` − bare, paired) in LOS,
    success and steps."""
    stems = [s for s, _, _ in SETUPS]
    labels = [lab for _, lab, _ in SETUPS]
    out = ["**Each method: LOS (exact) %, mean [95 % interval] over seeds; the UAV's lead along "
           "the rover's heading (the mean of each run's median); runs that reached both goals; "
           "runs with a collision (exact geometry):**", ""]  # fmt: skip
    rows = [f"| `{m}` | " + " | ".join(_absolute(data[s], m) for s in stems) + " |"
            for pair in PAIRS for m in pair]  # fmt: skip
    out.append(_table("method", labels, rows))
    diffs = (
        ("**What the navigation stack buys, LOS (exact), percentage points**, `+nav` − bare "
         "(paired, 95 % interval; * excludes 0):",
         lambda rs, a, b: _paired(rs, a, b, "los_fraction_exact", 100.0, 1)),
        ("**... success, percentage points**, `+nav` − bare:", _rate),
        ("**... steps**, `+nav` − bare:", lambda rs, a, b: _paired(rs, a, b, "steps", 1.0, 0)),
    )  # fmt: skip
    for title, cell in diffs:
        rows = [f"| `{a}` → `{b}` | " + " | ".join(cell(data[s], a, b) for s in stems) + " |"
                for a, b in PAIRS]  # fmt: skip
        out += ["", title, "", _table("bare → with the stack", labels, rows)]
    return "\n".join(out)
