"""Comparisons of methods over many seeds: the library behind ``mjlos compare``.

A :class:`Sweep` is every (method, seed) pair of one preset, mission, fidelity and episode
limit. :func:`run_sweep` runs the pairs not yet done (each through :func:`mjlos.experiments.study.run_job`,
the one place an episode is run) on a backend of :mod:`mjlos.experiments.backends`, appends every finished
row to ``OUT/results.jsonl`` at once, and writes the rows (``rows.csv``, ``rows.parquet`` when
pyarrow is importable) and the summary (``summary.json``, ``summary.md``, :func:`summarize`).

Resume rule: a row is reused when the journal holds one with the job's ``run_key`` (same
scenario, same options). ``OUT/sweep.json`` records what the folder's rows were made with
(preset, mission, fidelity, episode limit, the shared controller config); a sweep that differs
in any of those is refused, naming the difference. Other seeds or methods may be added freely.
The journal is a :class:`mjlos.experiments.journal.Journal`: one sweep writes it at a time, and each of its
rows is checked against the keys recomputed from its own seed and method (a row that does not
match, or of an unknown method, is dropped with one warning line).

The folder's ``rows.csv``, ``rows.parquet``, ``summary.json`` and ``summary.md`` always cover
every run the journal holds (one row per method and seed), whatever seeds and methods this sweep
asked for; :attr:`SweepResult.summary` is the summary of this sweep's own runs.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mjlos.core.missions import MISSIONS, Mission
from mjlos.core.scenarios import KINDS, scenario
from mjlos.core.world import PRESETS
from mjlos.errors import InputError
from mjlos.experiments import stats
from mjlos.experiments.backends import check_backend, imap_unordered
from mjlos.experiments.journal import (
    NOW,
    Journal,
    check_record,
    describe,
    folder_record,
    resume,
    rows_checked,
)
from mjlos.experiments.methods import METHODS
from mjlos.experiments.study import Job, RowKeys, RunOptions, result_row, run_job
from mjlos.io import (
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    ensure_writable_dir,
    to_json,
)

__all__ = [
    "COLUMNS",
    "TIMING_KEYS",
    "Column",
    "Sweep",
    "SweepResult",
    "fmt_rate",
    "run_sweep",
    "seed_span",
    "summarize",
    "summary_markdown",
    "table_columns",
    "throughput",
    "write_rows",
]

log = logging.getLogger(__name__)

FORMAT = "mjlos.compare/1"  # summary.json
SWEEP_FORMAT = "mjlos.sweep/2"  # sweep.json (mjlos.compare/1 before: a LEGACY record layout)
REFERENCE = "proposed"
# Wall-clock measures: they differ between two runs of the same episode.
TIMING_KEYS = ("exec_time_s", "step_time_ms_mean", "step_time_ms_p95", "cost_per_meter_ms_per_m",
               "plant_time_s")  # fmt: skip
LEADING = ("method", "seed", "preset", "kind", "mission", "fidelity", "reached", "collisions",
           "collisions_contact", "los_fraction_exact", "los_fraction_ray", "lead_m_median",
           "stalled", "steps", "error", "failure", "run_key")  # fmt: skip


@dataclass(frozen=True)
class Column:
    """One summary column: a rate (a yes/no per run) or a mean (a number per run)."""

    name: str
    label: str
    kind: str  # "rate" | "mean"
    get: Callable[[dict], object]


def _key(k: str) -> Callable[[dict], object]:
    return lambda r: r.get(k)


def _positive(k: str) -> Callable[[dict], object]:
    return lambda r: None if r.get(k) is None else r[k] > 0


COLUMNS = (
    Column("success", "success", "rate", _key("reached")),
    Column("collided", "runs collided", "rate", _positive("collisions")),
    Column("collisions", "collision steps", "mean", _key("collisions")),
    Column("contacts", "contact steps", "mean", _key("collisions_contact")),
    Column("los_exact", "LOS exact", "mean", _key("los_fraction_exact")),
    Column("los_ray", "LOS ray", "mean", _key("los_fraction_ray")),
    Column("lead_m", "lead [m]", "mean", _key("lead_m_median")),
    Column("stalled", "stalled", "rate", _key("stalled")),
    Column("exec_time_s", "T_exec [s]", "mean", _key("exec_time_s")),
    Column("step_ms", "step [ms]", "mean", _key("step_time_ms_mean")),
    Column("step_p95_ms", "step P95 [ms]", "mean", _key("step_time_ms_p95")),
    Column("cost_ms_per_m", "C_m [ms/m]", "mean", _key("cost_per_meter_ms_per_m")),
    Column("path_m", "path [m]", "mean", _key("path_length_m")),
    Column("smooth_uav_deg", "smooth UAV [°]", "mean", _key("smoothness_deg_uav")),
    Column("smooth_ugv_deg", "smooth UGV [°]", "mean", _key("smoothness_deg_ugv")),
    Column("steps", "steps", "mean", _key("steps")),
)


@dataclass(frozen=True)
class Sweep:
    """Every (method, seed) pair of one preset, mission, fidelity and episode limit."""

    preset: str = "dense"
    seeds: tuple[int, ...] = tuple(range(20))
    methods: tuple[str, ...] = (REFERENCE,)
    mission: Mission = field(default_factory=lambda: MISSIONS["forward"])
    fidelity: str = "rollout"
    max_steps: int = 4000
    kind: str = "plain"  # the scenario kind (:data:`mjlos.core.scenarios.KINDS`)
    reference: str | None = None  # the paired differences' (None: proposed if run, else the first)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InputError(f"--kind: expected one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.preset not in PRESETS:
            raise InputError(f"--preset: expected one of {', '.join(PRESETS)}, got {self.preset!r}")
        if not self.methods:
            raise InputError("--methods: expected at least one method, got none")
        for m in self.methods:
            if m not in METHODS:
                raise InputError(f"--methods: expected names from {', '.join(METHODS)}, got {m!r}")
        if self.reference is not None and self.reference not in self.methods:
            raise InputError(
                f"--reference: expected one of --methods {','.join(self.methods)}, "
                f"got {self.reference!r}"
            )
        if len(set(self.methods)) != len(self.methods):
            raise InputError(f"--methods: a method is named twice in {','.join(self.methods)!r}")
        s = self.seeds
        if not s or any(isinstance(x, bool) or not isinstance(x, int) or x < 0 for x in s):
            raise InputError(f"--seeds: expected one or more seeds >= 0, got {list(s)!r}")
        if len(set(s)) != len(s):
            raise InputError("--seeds: a seed is listed twice")
        if not isinstance(self.mission, Mission):
            raise InputError(f"--mission: expected a Mission, got {type(self.mission).__name__}")
        self.options(self.methods[0])  # validates fidelity and max_steps

    def options(self, method: str) -> RunOptions:
        """The run options of ``method`` in this sweep (the mission sets the shared config)."""
        return RunOptions(method=method, fidelity=self.fidelity, max_steps=self.max_steps,
                          config=self.mission.config(preset=self.preset))  # fmt: skip

    def jobs(self) -> list[Job]:
        """One job per (method, seed), methods outermost."""
        return [Job(self.preset, s, self.mission, self.options(m), kind=self.kind)
                for m in self.methods for s in self.seeds]  # fmt: skip

    def row_keys(self) -> RowKeys:
        """``keys(seed, method) -> (world_key, run_key)`` of this sweep's runs, any seed and
        registered method (those of :meth:`jobs`' :func:`~mjlos.experiments.study.run_job`)."""
        return RowKeys(lambda s: scenario(self.kind, self.preset, s, self.mission)[0],
                       lambda m: Job(self.preset, 0, self.mission, self.options(m),
                                     kind=self.kind).episode_options())  # fmt: skip

    def labels(self) -> dict:
        """What every row of this sweep says of itself besides its method and seed."""
        return {"preset": self.preset, "kind": self.kind, "mission": self.mission.name,
                "fidelity": self.fidelity}  # fmt: skip

    def manifest(self) -> dict:
        """What every row of an output folder must share: all but the seeds and methods (a
        :func:`~mjlos.experiments.journal.folder_record`)."""
        shared = self.options(REFERENCE).key()
        shared.pop("method")
        scenario = {"preset": self.preset, "kind": self.kind,
                    "mission": dataclasses.asdict(self.mission)}  # fmt: skip
        return json.loads(to_json(folder_record(SWEEP_FORMAT, shared, scenario), indent=None))


@dataclass(frozen=True)
class SweepResult:
    """The sweep's rows (jobs' order), how many were kept from the journal and how many run, the
    wall time of the new runs [s], the journal's rows dropped (edited, unknown method), the
    summary of this sweep's rows, and that of the whole folder (what its files hold)."""

    rows: list[dict]
    kept: int
    ran: int
    wall_s: float
    dropped: int = 0
    summary: dict = field(default_factory=dict)
    folder_summary: dict = field(default_factory=dict)

    @property
    def runs_per_s(self) -> float | None:
        return self.ran / self.wall_s if self.ran and self.wall_s > 0 else None


def _check_manifest(path: Path, want: dict) -> dict | None:
    """The folder's ``sweep.json`` (:func:`mjlos.experiments.journal.check_record`), refused,
    naming the first differences, where it records other options."""

    def refusal(diff: list) -> InputError:
        return InputError(
            f"--out {path.parent}: its rows were made with other options: "
            f"{describe(diff, NOW, shown=3)}; use another --out folder or the same options"
        )

    return check_record(path, want, "sweep manifest", refusal)


def _journal_row(value) -> tuple[dict | None, str | None]:
    """A line's row: a finished run (:func:`mjlos.experiments.study.result_row`) or a recorded failure (an
    ``error``, a seed and a run_key, which has no metrics)."""
    row, problem = result_row(value)
    if row is None and isinstance(value, dict) and isinstance(value.get("error"), str) and \
            isinstance(value.get("run_key"), str) and isinstance(value.get("seed"), int):  # fmt: skip
        return value, None
    return row, problem


def _held_rows(journal: Journal, sweep: Sweep, keys: RowKeys, trusted: bool) -> tuple[dict, int]:
    """The journal's rows by (method, seed), each checked against the keys of its own seed and
    method and the folder's labels, and how many were dropped. A finished run wins over a
    recorded failure of it; else the last one wins. Where the folder has no manifest, a row that
    does not match is refused instead."""
    held: dict[tuple[str, int], dict] = {}

    def refuse(row: dict, problem: str) -> InputError:
        return InputError(
            f"--out {journal.path.parent}: seed {row['seed']} of {row.get('method')} was "
            f"run on another scenario or with other options ({problem}); use another "
            "--out folder"
        )

    again = ("a sweep that asks for its run runs it again",
             "a sweep that asks for their runs runs them again")  # fmt: skip
    rows, dropped = rows_checked(journal, _journal_row, sweep.labels(), METHODS, keys,
                                 None if trusted else refuse, again)  # fmt: skip
    for row in rows:
        pair = (row["method"], row["seed"])
        if not (row.get("error") and pair in held and not held[pair].get("error")):
            held[pair] = row
    return held, dropped


def _folder_sweep(sweep: Sweep, held: dict) -> tuple[Sweep, list[dict]]:
    """The sweep that the folder's rows make up (this sweep's methods first, then the others in
    the journal's order; every seed, ascending) and its rows, methods outermost."""
    methods = list(dict.fromkeys([*sweep.methods, *(m for m, _ in held)]))
    methods = [m for m in methods if any(k[0] == m for k in held)] or list(sweep.methods)
    seeds = sorted({s for _, s in held}) or list(sweep.seeds)
    order = {m: i for i, m in enumerate(methods)}
    rows = [held[k] for k in sorted(held, key=lambda k: (order[k[0]], k[1]))]
    return dataclasses.replace(sweep, methods=tuple(methods), seeds=tuple(seeds)), rows


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    n_jobs: int = 1,
    backend: str = "process",
    address: str | None = None,
    on_row: Callable[[dict, bool], None] | None = None,
    retry_errors: bool = False,
) -> SweepResult:
    """Run every pair of ``sweep`` not yet in ``out/results.jsonl``; write rows and summary of
    every run the folder holds.

    ``on_row(row, kept)`` is called for each row kept from the journal, then for each new row as
    it finishes. A failing run is recorded with its cause (the row's ``error``) and the sweep
    goes on; ``retry_errors`` runs those again. Interrupted, the journal keeps every finished
    row and a rerun skips them. A second sweep while one writes the folder is refused.
    """
    check_backend(backend, n_jobs, address)
    folder = ensure_writable_dir(out, "--out")
    jobs = sweep.jobs()
    keys = sweep.row_keys()
    job_keys = [keys(j.seed, j.options.method)[1] for j in jobs]

    def read(journal: Journal, trusted: bool) -> tuple[dict, int]:
        return _held_rows(journal, sweep, keys, trusted)

    with resume(folder / "results.jsonl", "sweep", folder / "sweep.json", sweep.manifest(),
                _check_manifest, read) as (journal, (held, dropped)):  # fmt: skip
        rows: list = [held.get((j.options.method, j.seed)) for j in jobs]
        rows = [r if r is not None and r["run_key"] == k else None for r, k in zip(rows, job_keys)]
        if retry_errors:
            rows = [None if r is not None and r.get("error") else r for r in rows]
        kept = sum(r is not None for r in rows)
        if on_row is not None:
            for r in rows:
                if r is not None:
                    on_row(r, True)
        todo = [i for i, r in enumerate(rows) if r is None]
        t0 = time.perf_counter()
        for j, row in imap_unordered(run_job, [jobs[i] for i in todo], n_jobs, backend, address):
            job = jobs[todo[j]]
            rows[todo[j]] = held[(job.options.method, job.seed)] = row
            journal.append(row)
            if on_row is not None:
                on_row(row, False)
        wall = time.perf_counter() - t0
    whole, folder_rows = _folder_sweep(sweep, held)
    write_rows(folder, folder_rows)
    summary = summarize(folder_rows, whole)
    summary["throughput"] = {"backend": backend, "jobs": n_jobs, "address": address,
                             "ran": len(todo), "kept": kept, "wall_s": wall,
                             "runs_per_s": len(todo) / wall if todo and wall > 0 else None}  # fmt: skip
    atomic_write_json(folder / "summary.json", summary)
    atomic_write_text(folder / "summary.md", summary_markdown(summary))
    return SweepResult(rows, kept, len(todo), wall, dropped, summarize(rows, sweep), summary)


def throughput(
    sweep: Sweep, settings: Sequence[tuple[str, int]], folder: str | Path, repeat: int = 1
) -> list[dict]:
    """Runs per second of the whole ``sweep`` for each ``(backend, n_jobs)``, measured side by
    side: every repetition runs the sweep from nothing into its own subfolder of ``folder``,
    the settings alternating, and the fastest is kept. The process pool's start is inside the
    time (a sweep starts one); Ray's runtime is started before the clock (``init_s``) and the
    tasks' time is ``wall_s``. One episode is run first so that the compiled code is cached."""
    run_job(sweep.jobs()[0])
    best: dict = {}
    for rep in range(repeat):
        for backend, n in settings:
            init = 0.0
            if backend == "ray":
                import ray

                t0 = time.perf_counter()
                ray.init(num_cpus=n, include_dashboard=False)
                init = time.perf_counter() - t0
            try:
                res = run_sweep(sweep, Path(folder) / f"{backend}{n}_{rep}", n, backend)
            finally:
                if backend == "ray":
                    ray.shutdown()
            r = {"backend": backend, "jobs": n, "runs": res.ran, "wall_s": res.wall_s,
                 "runs_per_s": res.runs_per_s, "init_s": init}  # fmt: skip
            if (backend, n) not in best or r["wall_s"] < best[backend, n]["wall_s"]:
                best[backend, n] = r
    return list(best.values())


# --- rows ---------------------------------------------------------------------------------------
def _cell(v):
    return to_json(v, indent=None) if isinstance(v, (dict, list, tuple)) else v


def table_columns(rows: Sequence[dict]) -> list[str]:
    """The rows' keys: :data:`LEADING` first, then the others sorted."""
    keys = set().union(*(r.keys() for r in rows)) if rows else set()
    return [k for k in LEADING if k in keys] + sorted(keys - set(LEADING))


def write_rows(folder: Path, rows: Sequence[dict]) -> list[Path]:
    """``rows.csv`` and, when pyarrow is importable, ``rows.parquet``: one row per run, nested
    values as JSON text, missing values empty (CSV) or null (Parquet)."""
    cols = table_columns(rows)
    records = [{k: _cell(r.get(k)) for k in cols} for r in rows]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    w.writerows(records)
    written = [atomic_write_text(folder / "rows.csv", buf.getvalue())]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    table = pa.Table.from_pylist(records)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    written.append(atomic_write_bytes(folder / "rows.parquet", sink.getvalue().to_pybytes()))
    return written


# --- summary ------------------------------------------------------------------------------------
def _interval(iv: stats.Interval) -> dict:
    return {"value": iv.value, "lo": iv.lo, "hi": iv.hi, "n": iv.n}


def _column_stats(col: Column, rows: list[dict], level: float) -> dict:
    vals = [col.get(r) for r in rows]
    vals = [v for v in vals if v is not None]
    if col.kind == "rate":
        return {"kind": "rate", "k": int(sum(bool(v) for v in vals)),
                **_interval(stats.wilson_ci(int(sum(bool(v) for v in vals)), len(vals), level))}  # fmt: skip
    return {"kind": "mean", **_interval(stats.mean_ci([float(v) for v in vals], level))}


def _paired_stats(col: Column, pairs: list[tuple[dict, dict]], level: float) -> dict:
    both = [(col.get(a), col.get(b)) for a, b in pairs]
    both = [(x, y) for x, y in both if x is not None and y is not None]
    if col.kind == "rate":
        iv = stats.paired_rate_ci([bool(x) for x, _ in both], [bool(y) for _, y in both], level)
    else:
        iv = stats.paired_mean_ci([float(x) for x, _ in both], [float(y) for _, y in both], level)
    return _interval(iv)


def summarize(rows: Sequence[dict], sweep: Sweep | None = None, level: float = 0.95) -> dict:
    """Per method, every :data:`COLUMNS` figure with its confidence interval, and its paired
    difference against the reference on the same seeds (``sweep.reference``; else ``proposed``
    where it ran, else the first method).

    Means: the Student t-interval over seeds; rates: the Wilson score interval; paired
    differences: the t-interval of the per-seed differences (means) or Newcombe's hybrid score
    interval (rates). A run that failed (``error``) counts as not reaching its goals and is left
    out of every other figure; a pair is used only where both runs completed.
    """
    methods = list(sweep.methods) if sweep else list(dict.fromkeys(r["method"] for r in rows))
    by_method = {m: [r for r in rows if r.get("method") == m] for m in methods}
    reference = sweep.reference if sweep is not None and sweep.reference else None
    if reference is None:
        reference = REFERENCE if REFERENCE in methods or not methods else methods[0]
    ref = {r["seed"]: r for r in by_method.get(reference, []) if not r.get("error")}
    out: dict = {
        "format": FORMAT,
        "level": level,
        "intervals": {
            "mean": "Student t-interval over seeds",
            "rate": "Wilson score interval",
            "paired_mean": "t-interval of the per-seed differences",
            "paired_rate": "Newcombe hybrid score interval (paired)",
        },
        "reference": reference if ref else None,
        "methods": {},
        "failures": [],
    }
    if sweep is not None:
        out["setup"] = {"preset": sweep.preset, "kind": sweep.kind, "mission": dataclasses.asdict(sweep.mission),
                        "fidelity": sweep.fidelity, "max_steps": sweep.max_steps,
                        "seeds": list(sweep.seeds), "methods": methods}  # fmt: skip
    for m, rs in by_method.items():
        ok = [r for r in rs if not r.get("error")]
        cols = {}
        for col in COLUMNS:
            cols[col.name] = _column_stats(col, rs if col.name == "success" else ok, level)
        if rs and cols["success"]["n"] != len(rs):  # an errored run counts as not reached
            k = sum(bool(r.get("reached")) for r in rs)
            cols["success"] = {
                "kind": "rate",
                "k": k,
                **_interval(stats.wilson_ci(k, len(rs), level)),
            }
        entry = {"runs": len(rs), "errors": len(rs) - len(ok), "columns": cols}
        if ref and m != reference:
            pairs = [(r, ref[r["seed"]]) for r in ok if r["seed"] in ref]
            entry["vs_reference"] = {c.name: _paired_stats(c, pairs, level) for c in COLUMNS}
        out["methods"][m] = entry
        for r in rs:
            cause = r.get("error") or r.get("failure")
            if cause:
                out["failures"].append({"method": m, "seed": r["seed"], "error": bool(r.get("error")),
                                        "cause": cause})  # fmt: skip
    return out


def seed_span(seeds: Sequence[int]) -> str:
    """``"0–39"`` for a run of consecutive seeds, else the seeds separated by commas."""
    seeds = list(seeds)
    if seeds and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}–{seeds[-1]}"
    return ",".join(map(str, seeds))


def _decimals(half: float | None, value: float) -> int:
    scale = half if half else abs(value)
    if not scale or not np.isfinite(scale):
        return 2
    return int(min(6, max(0, 1 - np.floor(np.log10(scale)))))


def _fmt_mean(c: dict) -> str:
    v = c.get("value")
    if v is None:
        return "–"
    half = None if c.get("lo") is None else (c["hi"] - c["lo"]) / 2
    if half is not None and half <= 1e-9 * max(1.0, abs(v)):
        half = 0.0  # every seed gave the same value
    if abs(v) <= 1e-9 and not half:
        return "0"
    if 0 < abs(v) < 1e-4 and (half or 0) < 1e-4:
        return f"{v:.2e}" + ("" if half is None else f" ± {half:.1e}")
    if not half:
        d = _decimals(None, v) + (half is None)
        return f"{v:.{d}f}" + (" ± 0" if half == 0.0 else "")
    d = _decimals(half, v)
    return f"{v:.{d}f} ± {half:.{d}f}"


def fmt_rate(c: dict) -> str:
    if c.get("value") is None:
        return "–"
    return f"{100 * c['value']:.0f} % [{100 * c['lo']:.0f}, {100 * c['hi']:.0f}]"


def _fmt_diff(c: dict, kind: str) -> str:
    v = c.get("value")
    if v is None:
        return "–"
    if c.get("lo") is None:
        return f"{v:+.3g}"
    star = "*" if c["lo"] > 0 or c["hi"] < 0 else ""
    if kind == "rate":
        return f"{100 * v:+.0f} pp [{100 * c['lo']:+.0f}, {100 * c['hi']:+.0f}]{star}"
    d = _decimals((c["hi"] - c["lo"]) / 2, v)
    return f"{v:+.{d}f} [{c['lo']:+.{d}f}, {c['hi']:+.{d}f}]{star}"


def summary_markdown(
    summary: dict, max_failures: int = 5, columns: Sequence[str] | None = None
) -> str:
    """The summary as Markdown: a per-method table, the paired differences, the failures
    (``columns``: the names of the :data:`COLUMNS` to show, default all)."""
    shown = [c for c in COLUMNS if columns is None or c.name in columns]
    lvl = f"{100 * summary['level']:g} %"
    lines = []
    s = summary.get("setup")
    if s:
        m = s["mission"]
        seeds = s["seeds"]
        span = seed_span(seeds)
        kind = "" if s.get("kind", "plain") == "plain" else f" ({s['kind']})"
        lines += [f"# {s['preset']}{kind}, mission {m['name']} (lead {m['lead']:g} m, altitude {m['altitude']:.3g} m), "
                  f"{s['fidelity']}, seeds {span} ({len(seeds)}), at most {s['max_steps']} steps", ""]  # fmt: skip
    lines += [f"Per method: mean ± half-width of the {lvl} t-interval over seeds; rates (success, runs "
              f"collided, stalled): % with the {lvl} Wilson interval. – : not measured at this "
              "fidelity.", ""]  # fmt: skip
    head = ["method", "runs", "errors", *(c.label for c in shown)]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, e in summary["methods"].items():
        cells = [fmt_rate(e["columns"][c.name]) if c.kind == "rate" else _fmt_mean(e["columns"][c.name])
                 for c in shown]  # fmt: skip
        lines.append("| " + " | ".join([name, str(e["runs"]), str(e["errors"]), *cells]) + " |")
    diffs = {n: e["vs_reference"] for n, e in summary["methods"].items() if "vs_reference" in e}
    if diffs:
        lines += ["", f"Paired differences against {summary['reference']} on the same seeds: mean "
                  f"difference [{lvl} CI] (t-interval of per-seed differences; rates in percentage "
                  "points, Newcombe's paired interval); * the interval excludes 0.", ""]  # fmt: skip
        head = ["method", "pairs", *(c.label for c in shown)]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for name, d in diffs.items():
            cells = [_fmt_diff(d[c.name], c.kind) for c in shown]
            lines.append("| " + " | ".join([name, str(d["success"]["n"]), *cells]) + " |")
    fails = summary.get("failures", [])
    if fails and max_failures > 0:
        lines += ["", "Failures (errors, collisions, stalls, goals missed), the first "
                  f"{max_failures} of each method:", ""]  # fmt: skip
        for name in summary["methods"]:
            mine = [f for f in fails if f["method"] == name]
            for f in mine[:max_failures]:
                kind = "error" if f["error"] else "failure"
                lines.append(f"- {name} seed {f['seed']} ({kind}): {f['cause']}")
            if len(mine) > max_failures:
                lines.append(f"- {name}: {len(mine) - max_failures} more")
    return "\n".join(lines) + "\n"
