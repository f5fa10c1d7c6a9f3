"""``mjlos compare`` and its library: the 20-seed comparison, resume, failures, bad input, Ray."""

import csv
import dataclasses
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from mjlos.core.missions import MISSIONS
from mjlos.experiments import compare
from mjlos.experiments.compare import COLUMNS, TIMING_KEYS, Sweep, run_sweep, summarize
from mjlos.experiments.episode import ScriptedPolicy
from mjlos.experiments.methods import ABLATIONS, METHODS, Method
from mjlos.tools.cli import main

ABLATION_NAMES = [name for name, _, _ in ABLATIONS]
CI_METHODS = ["proposed", "paper", *ABLATION_NAMES]


def _untimed(rows):
    return [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in rows]


def test_ablations_are_registered_and_change_one_thing():
    base = METHODS["proposed"].configure()
    for name, _doc, overrides in ABLATIONS:
        cfg = METHODS[name].configure()
        changed = {k for k in overrides if getattr(cfg, k) != getattr(base, k)}
        assert changed == set(overrides), name
        assert METHODS[name].description.startswith("ablation:")


def test_twenty_seed_dense_comparison_has_every_column(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = ["compare", "--preset", "dense", "--seeds", "0-19", "--methods", ",".join(CI_METHODS),
            "--fidelity", "rollout", "--jobs", "2", "--no-progress", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    md = (out / "summary.md").read_text()
    # the terminal shows the narrow table (issue 21), the file every column
    from mjlos.tools.compare import TERMINAL_COLUMNS

    shown = [line for line in printed.splitlines() if line.startswith("| ")]
    labels = [c.label for c in COLUMNS if c.name in TERMINAL_COLUMNS]
    assert [c.strip() for c in shown[0].strip("|").split("|")] == [
        "method",
        "runs",
        "errors",
        *labels,
    ]
    assert max(map(len, shown)) <= 140, max(map(len, shown))  # measured: 135
    assert f"every column: {out}/summary.md" in printed
    table = [line for line in md.splitlines() if line.startswith("| ")]
    header = [c.strip() for c in table[0].strip("|").split("|")]
    assert header == ["method", "runs", "errors", *(c.label for c in COLUMNS)]
    rows_md = {line.split("|")[1].strip(): line for line in table[1 : 1 + len(CI_METHODS)]}
    assert list(rows_md) == CI_METHODS
    for line in rows_md.values():
        assert len(line.strip("|").split("|")) == len(header)
    s = json.loads((out / "summary.json").read_text())
    assert s["setup"]["seeds"] == list(range(20)) and s["setup"]["fidelity"] == "rollout"
    rollout_only = {"contacts", "los_ray"}  # measured in MuJoCo only
    for name in CI_METHODS:
        m = s["methods"][name]
        assert m["runs"] == 20 and m["errors"] == 0, name
        for c in COLUMNS:
            cell = m["columns"][c.name]
            if c.name in rollout_only:
                assert cell["value"] is None
                continue
            assert cell["n"] == 20 and cell["value"] is not None, (name, c.name)
            assert cell["lo"] <= cell["value"] <= cell["hi"], (name, c.name)
        if name != "proposed":
            assert m["vs_reference"]["steps"]["n"] == 20
    # the proposed controller: every seed reached, no collision
    prop = s["methods"]["proposed"]["columns"]
    assert prop["success"]["k"] == 20 and prop["collided"]["k"] == 0
    # paper's Algorithm 1 drives through cylinders: the paired difference says so
    assert s["methods"]["paper"]["vs_reference"]["collided"]["lo"] > 0
    with (out / "rows.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 20 * len(CI_METHODS)
    assert {(r["method"], int(r["seed"])) for r in rows} == {
        (m, s) for m in CI_METHODS for s in range(20)
    }
    pq = pytest.importorskip("pyarrow.parquet")
    t = pq.read_table(out / "rows.parquet")
    assert t.num_rows == len(rows) and "step_time_ms_p95" in t.column_names


def test_mujoco_fidelity_fills_the_ray_and_contact_columns(tmp_path):
    sweep = Sweep(preset="sparse", seeds=(0, 1), methods=("proposed",), fidelity="kinematic",
                  max_steps=40)  # fmt: skip
    run_sweep(sweep, tmp_path)
    cols = json.loads((tmp_path / "summary.json").read_text())["methods"]["proposed"]["columns"]
    assert cols["los_ray"]["n"] == 2 and cols["contacts"]["n"] == 2
    assert "±" in (tmp_path / "summary.md").read_text()


def test_interrupted_sweep_resumes_with_the_same_rows(tmp_path):
    sweep = Sweep(seeds=tuple(range(4)), methods=("proposed", "no_dd"), max_steps=150)
    whole = run_sweep(sweep, tmp_path / "whole").rows
    seen = []

    def stop_after_three(row, kept):
        seen.append(row)
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sweep, tmp_path / "cut", on_row=stop_after_three)
    journal = (tmp_path / "cut" / "results.jsonl").read_text().splitlines()
    assert len(journal) == 3 and not (tmp_path / "cut" / "summary.json").exists()
    kept = []
    res = run_sweep(sweep, tmp_path / "cut", on_row=lambda r, k: kept.append(k))
    assert (res.kept, res.ran) == (3, 5) and kept[:3] == [True] * 3 and not any(kept[3:])
    assert _untimed(res.rows) == _untimed(whole)
    again = run_sweep(sweep, tmp_path / "cut")
    assert (again.kept, again.ran) == (8, 0)
    # more seeds in the same folder: only the new pairs run
    more = run_sweep(Sweep(seeds=tuple(range(5)), methods=("proposed", "no_dd"), max_steps=150),
                     tmp_path / "cut")  # fmt: skip
    assert (more.kept, more.ran) == (8, 2)


def test_rerun_with_other_options_is_refused(tmp_path, capsys):
    out = str(tmp_path / "o")
    base = ["compare", "--seeds", "0-1", "--methods", "proposed", "--no-progress", "--out", out]
    assert main([*base, "--max-steps", "30"]) == 0
    capsys.readouterr()
    assert main([*base, "--max-steps", "40"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "max_steps=30 (now 40)" in err and "--out" in err
    assert main([*base, "--max-steps", "30", "--mission", "fig8"]) == 2
    assert "mission" in capsys.readouterr().err


def _nan_policy(world, cfg, r_u, r_v):
    return ScriptedPolicy(lambda x_u, x_v: (np.full(3, np.nan), np.zeros(3)))


def _raising_policy(world, cfg, r_u, r_v):
    raise RuntimeError("the planner exploded")


def test_failing_runs_are_recorded_and_the_sweep_goes_on(tmp_path, monkeypatch):
    monkeypatch.setitem(METHODS, "boom", Method("boom", "raises", build=_raising_policy))
    monkeypatch.setitem(METHODS, "nanny", Method("nanny", "NaN velocities", build=_nan_policy))
    sweep = Sweep(seeds=(0, 1), methods=("proposed", "boom", "nanny"), max_steps=60)
    res = run_sweep(sweep, tmp_path)
    by = {(r["method"], r["seed"]): r for r in res.rows}
    assert by[("boom", 0)]["error"] == "RuntimeError: the planner exploded"
    assert "finite" in by[("nanny", 1)]["error"]
    assert all(by[("proposed", s)].get("error") is None for s in (0, 1))
    assert all(by[k]["run_key"] for k in by)  # journaled under their key, skipped on a rerun
    s = json.loads((tmp_path / "summary.json").read_text())
    assert (
        s["methods"]["boom"]["errors"] == 2 and s["methods"]["boom"]["columns"]["success"]["k"] == 0
    )
    assert s["methods"]["boom"]["columns"]["success"]["n"] == 2
    assert "the planner exploded" in (tmp_path / "summary.md").read_text()
    again = run_sweep(sweep, tmp_path)
    assert again.ran == 0
    retried = run_sweep(sweep, tmp_path, retry_errors=True)
    assert retried.ran == 4 and retried.kept == 2


@pytest.mark.parametrize(
    "args,message",
    [
        (["--methods", "proposed,warp"], "--methods: expected names from"),
        (["--seeds", ""], "--seeds"),
        (["--seeds", "9-3"], "backwards"),
        (["--jobs", "0"], "--jobs: expected an integer >= 1 (at most 4096), got 0"),
        (["--address", "auto"], "--address: only for --backend ray"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, args, message):
    assert main(["compare", "--out", str(tmp_path / "o"), "--no-progress", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "o" / "results.jsonl").exists()


def test_out_that_is_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["compare", "--seeds", "0", "--no-progress", "--out", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert "--out: cannot write" in err and len(err.splitlines()) == 1


def test_summary_statistics_on_known_rows():
    rows = []
    for seed, (a, b) in enumerate([(10, 12), (20, 21), (30, 33), (40, 40)]):
        rows.append({"method": "proposed", "seed": seed, "steps": a, "reached": True})
        rows.append({"method": "other", "seed": seed, "steps": b, "reached": seed % 2 == 0})
    s = summarize(rows)
    steps = s["methods"]["proposed"]["columns"]["steps"]
    assert steps["value"] == 25 and steps["n"] == 4
    half = 3.18244631 * np.std([10, 20, 30, 40], ddof=1) / 2
    assert steps["hi"] == pytest.approx(25 + half)
    d = s["methods"]["other"]["vs_reference"]["steps"]
    assert d["value"] == pytest.approx(1.5) and d["n"] == 4  # differences 2, 1, 3, 0
    assert s["methods"]["other"]["columns"]["success"]["k"] == 2
    assert s["methods"]["other"]["vs_reference"]["success"]["value"] == pytest.approx(-0.5)


def test_ray_gives_the_same_rows_as_the_process_pool(tmp_path):
    ray = pytest.importorskip("ray")
    sweep = Sweep(preset="sparse", seeds=(0, 1, 2), methods=("proposed", "paper"), max_steps=200,
                  mission=MISSIONS["fig8"])  # fmt: skip
    pool = run_sweep(sweep, tmp_path / "pool", n_jobs=2)
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        by_ray = run_sweep(sweep, tmp_path / "ray", n_jobs=2, backend="ray")
        assert ray.is_initialized()  # a runtime the caller started is left running
    finally:
        ray.shutdown()
    assert by_ray.ran == 6 and _untimed(by_ray.rows) == _untimed(pool.rows)
    assert (tmp_path / "ray" / "rows.csv").read_text().count("\n") == 7


def test_table_columns_lead_with_the_identity():
    cols = compare.table_columns([{"zeta": 1, "seed": 0, "method": "m"}, {"alpha": 2, "seed": 1}])
    assert cols == ["method", "seed", "alpha", "zeta"]


def test_two_sweeps_never_write_one_journal(tmp_path):
    fcntl = pytest.importorskip("fcntl")
    sweep = Sweep(seeds=(0,), max_steps=20)
    run_sweep(sweep, tmp_path)
    with (tmp_path / "results.jsonl").open("a") as other:
        fcntl.flock(other.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)  # a sweep still running there
        with pytest.raises(compare.InputError, match="another sweep is writing"):
            run_sweep(Sweep(seeds=(0, 1), max_steps=20), tmp_path)
    assert run_sweep(Sweep(seeds=(0, 1), max_steps=20), tmp_path).ran == 1


def test_scenario_kind_is_part_of_the_sweep(tmp_path, capsys):
    out = str(tmp_path / "k")
    base = ["compare", "--seeds", "0-1", "--methods", "proposed", "--max-steps", "40", "--no-progress",
            "--out", out]  # fmt: skip
    assert main([*base, "--kind", "nlos_start"]) == 0
    assert "(nlos_start)" in (tmp_path / "k" / "summary.md").read_text()
    rows = list(csv.DictReader((tmp_path / "k" / "rows.csv").open()))
    assert {r["kind"] for r in rows} == {"nlos_start"}
    capsys.readouterr()
    assert main(base) == 2  # the same folder, another scenario kind: refused
    assert "kind='nlos_start' (now 'plain')" in capsys.readouterr().err


@pytest.mark.slow
def test_a_two_node_ray_cluster_gives_the_process_pools_rows(tmp_path):
    """A real cluster: a head node and a second node joined to it (``ray start --address``),
    both on this machine with one CPU each; the sweep's rows are the process pool's."""
    ray = pytest.importorskip("ray")
    exe = shutil.which("ray") or str(Path(sys.executable).parent / "ray")
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    port = 6391
    short = tempfile.mkdtemp(prefix="ray", dir="/tmp")  # its sockets' paths must stay short
    common = ["--node-ip-address=127.0.0.1", "--num-cpus=1", "--disable-usage-stats"]
    head = [exe, "start", "--head", f"--port={port}", "--include-dashboard=false",
            f"--temp-dir={short}", *common]  # fmt: skip
    node = [exe, "start", f"--address=127.0.0.1:{port}", "--node-manager-port=6392",
            "--object-manager-port=6393", *common]  # fmt: skip
    sweep = Sweep(preset="sparse", seeds=(0, 1, 2), methods=("proposed", "paper"), max_steps=200,
                  mission=MISSIONS["fig8"])  # fmt: skip
    pool = run_sweep(sweep, tmp_path / "pool", n_jobs=2)
    try:
        subprocess.run(head, env=env, check=True, capture_output=True, timeout=120)
        subprocess.run(node, env=env, check=True, capture_output=True, timeout=120)
        ray.init(address=f"127.0.0.1:{port}")
        try:
            alive = [n for n in ray.nodes() if n["Alive"]]
            assert len(alive) == 2 and ray.cluster_resources()["CPU"] == 2
            by_ray = run_sweep(sweep, tmp_path / "ray", n_jobs=2, backend="ray",
                               address=f"127.0.0.1:{port}")  # fmt: skip
        finally:
            ray.shutdown()
    finally:
        subprocess.run([exe, "stop", "--force"], env=env, capture_output=True, timeout=120)
        shutil.rmtree(short, ignore_errors=True)
    assert by_ray.ran == 6 and _untimed(by_ray.rows) == _untimed(pool.rows)


def test_the_hard_setup_ablations_are_what_docs_compare_md_says(tmp_path):
    """docs/compare.md's ablation rows for dense lead15, seeds 0-49 (rollout), at the stated
    figures: the barrier keeps 8 of 50 runs (16 %) off the cylinders, the viewpoint search buys
    2.05 pp of LOS, the route 441 steps, the LOS modulation costs 183."""
    from mjlos.core.missions import get_mission
    from mjlos.experiments.compare import Sweep, run_sweep

    sweep = Sweep(preset="dense", mission=get_mission("lead15"), seeds=tuple(range(50)),
                  methods=("proposed", "no_search", "no_route", "no_los_mod", "no_barrier"))  # fmt: skip
    m = run_sweep(sweep, tmp_path / "abl", n_jobs=2).summary["methods"]
    assert m["proposed"]["columns"]["collided"]["k"] == 0
    assert m["no_barrier"]["columns"]["collided"]["k"] == 8
    d = m["no_search"]["vs_reference"]["los_exact"]
    assert round(100 * d["value"], 2) == -2.05 and d["hi"] < 0
    assert round(m["no_route"]["vs_reference"]["steps"]["value"]) == 441
    assert round(m["no_los_mod"]["vs_reference"]["steps"]["value"]) == 183


# --- equal scaffolding (issue 21) ---------------------------------------------------------------
def _scaffolding_data():
    from mjlos.experiments.docdata import read_rows
    from mjlos.experiments.scaffolding import SETUPS

    folder = Path(__file__).resolve().parents[1] / "docs" / "data" / "scaffolding"
    return {s: read_rows(folder / f"{s}.jsonl") for s, _, _ in SETUPS}


def test_the_scaffolding_tables_are_made_from_the_saved_rows():
    """docs/compare.md's scaffolding tables are :func:`~mjlos.experiments.scaffolding.tables` of the
    rows saved in docs/data/scaffolding/, and every sweep there has all its runs."""
    from mjlos.experiments.scaffolding import PAIRS, SETUPS, tables

    data = _scaffolding_data()
    doc = (Path(__file__).resolve().parents[1] / "docs" / "compare.md").read_text()
    assert tables(data) in doc
    for stem, _, opts in SETUPS:
        n = len(opts.get("seeds", range(20)))
        methods = {m for (m, _) in data[stem]}
        want = {m for p in PAIRS for m in p} - ({"dwa", "dwa_nav", "vo", "vo_nav"}
                                                if opts.get("fidelity") == "dynamic" else set())  # fmt: skip
        assert methods == want and len(data[stem]) == n * len(want)


@pytest.mark.parametrize(("stem", "method", "seed"), [("dense_fig8", "cbf", 3),
                         ("dense_lead15", "apf_nav", 5), ("dense_fig8", "proposed_bare", 0),
                         ("dense_sudden_occluder", "vo_nav", 2)])  # fmt: skip
def test_saved_scaffolding_rows_are_what_a_rerun_gives(stem, method, seed):
    """A run rerun through the sweep's own jobs gives its saved row: the same run key (the
    same scenario and options) and the same figures, bit for bit (locked versions)."""
    from mjlos.experiments.scaffolding import SETUPS
    from mjlos.experiments.study import run_job

    opts = dict(next(o for s, _, o in SETUPS if s == stem))
    opts["mission"] = MISSIONS[opts.get("mission", "forward")]
    opts.pop("seeds", None)
    job = Sweep(preset="dense", seeds=(seed,), methods=(method,), **opts).jobs()[0]
    row, saved = run_job(job), _scaffolding_data()[stem][(method, seed)]
    for k in ("run_key", "reached", "collisions", "steps", "los_fraction_exact", "lead_m_median"):
        assert row[k] == saved[k], k


def test_the_readme_states_what_the_scaffolding_rows_give():
    """The README's equal-scaffolding bullet, figure by figure, from the saved rows."""
    data = _scaffolding_data()
    readme = " ".join((Path(__file__).resolve().parents[1] / "README.md").read_text().split())
    hard = ("dense_fig8", "dense_lead15")

    def los(stem, m):
        rs = data[stem]
        return 100 * np.mean([r["los_fraction_exact"] for (mm, _), r in rs.items() if mm == m])

    def span(values, digits=0):
        return f"{min(values):.{digits}f}–{max(values):.{digits}f}"

    nav = [los(s, m) for s in hard for m in ("apf_nav", "dwa_nav", "vo_nav")]
    bare = [los(s, m) for s in hard for m in ("apf", "dwa", "vo")]
    assert f"keep LOS on {span(np.floor(nav))[:2]}–{round(max(nav)):.0f} % of the steps" in readme
    assert f"(bare: {span(np.round(bare))} %)" in readme
    assert f"the proposed method keeps {min(los(s, 'proposed') for s in hard):.1f}–100 %" in readme
    extra = []
    for stem in data:
        rs = data[stem]
        seeds = sorted(s for (m, s) in rs if m == "proposed")
        extra.append(np.mean([rs[("proposed_bare", s)]["steps"] - rs[("proposed", s)]["steps"]
                              for s in seeds]))  # fmt: skip
    assert f"takes {span(extra)} more steps" in readme
    collided = {s: 100 * np.mean([r["collisions"] > 0 for (m, _), r in data[s].items()
                                  if m == "proposed_bare"]) for s in data}  # fmt: skip
    plain = [collided[s] for s in ("dense_fig8", "dense_lead15", "dense_forward")]
    assert (
        f"{span(plain)} % of its runs collide ({collided['dense_sudden_occluder']:.0f} %" in readme
    )
    for stem in ("dense_fig8", "dense_lead15", "dense_forward", "dense_fig8_dynamic"):
        assert los(stem, "cbf") == 100.0
    lead = {m: np.mean([r["lead_m_median"] for (mm, _), r in data["dense_fig8"].items() if mm == m])
            for m in ("cbf", "proposed")}  # fmt: skip
    assert (
        f"({lead['cbf']:.1f} m of a 15 m lead on `fig8`, against {lead['proposed']:.1f} m)"
        in readme
    )
    occ = data["dense_sudden_occluder"]
    reached = {m: sum(r["reached"] for (mm, _), r in occ.items() if mm == m)
               for m in ("cbf", "cbf_nav", "proposed")}  # fmt: skip
    assert f"{reached['cbf']}/20 reached ({reached['cbf_nav']}/20 with the stack)" in readme
    assert f"against the proposed method's {reached['proposed']}/20" in readme


# --- the 100-seed tables of docs/compare.md (issue 21: pins equal to the claims) -------------------
HUNDRED = {  # docs/data/<folder>: its methods, the columns its tables show
    "baselines": (("proposed", "proposed_pred", "apf", "dwa", "vo", "paper"),
                  ("success", "collided", "los_exact", "lead_m", "stalled", "step_p95_ms",
                   "path_m", "smooth_uav_deg", "smooth_ugv_deg", "steps")),
    "ablations": (("proposed", "paper", "no_los_mod", "no_recovery", "no_dd", "softmin_blockage",
                   "eq35"),
                  ("success", "collided", "los_exact", "lead_m", "stalled", "path_m",
                   "smooth_uav_deg", "smooth_ugv_deg", "steps")),
}  # fmt: skip
HUNDRED_SETUPS = [(p, m) for p in ("dense", "sparse") for m in ("forward", "fig8")]


def _hundred_rows(folder):
    from mjlos.experiments.docdata import read_rows

    base = Path(__file__).resolve().parents[1] / "docs" / "data" / folder
    return {(p, m): read_rows(base / f"{p}_{m}.jsonl") for p, m in HUNDRED_SETUPS}


def _hundred_sweep(folder, preset, mission):
    return Sweep(preset=preset, mission=MISSIONS[mission], seeds=tuple(range(100)),
                 methods=HUNDRED[folder][0])  # fmt: skip


@pytest.mark.parametrize("folder", sorted(HUNDRED))
def test_the_100_seed_tables_are_the_saved_rows(folder):
    """docs/compare.md's 100-seed tables (the methods and the baselines; the ablations, with their
    paired tables) are the summaries of the rows saved in docs/data/<folder>/, every run there."""
    from mjlos.experiments.docdata import paired_table, summary_table

    doc = (Path(__file__).resolve().parents[1] / "docs" / "compare.md").read_text()
    methods, shown = HUNDRED[folder]
    for (preset, mission), rows in _hundred_rows(folder).items():
        assert len(rows) == 100 * len(methods)
        sweep = _hundred_sweep(folder, preset, mission)
        assert summary_table(rows, sweep, shown) in doc, (preset, mission)
        if folder == "ablations":
            assert paired_table(rows, sweep, shown) in doc, (preset, mission)


@pytest.mark.parametrize(("folder", "preset", "mission", "method", "seed"),
                         [("baselines", "dense", "fig8", "dwa", 7),
                          ("baselines", "sparse", "forward", "apf", 16),
                          ("baselines", "dense", "forward", "proposed", 42),
                          ("ablations", "dense", "fig8", "no_los_mod", 11)])  # fmt: skip
def test_saved_100_seed_rows_are_what_a_rerun_gives(folder, preset, mission, method, seed):
    from mjlos.experiments.study import run_job

    sweep = dataclasses.replace(_hundred_sweep(folder, preset, mission), seeds=(seed,),
                                methods=(method,))  # fmt: skip
    row, saved = run_job(sweep.jobs()[0]), _hundred_rows(folder)[(preset, mission)][(method, seed)]
    for k in ("run_key", "reached", "collisions", "steps", "los_fraction_exact", "lead_m_median",
              "stalled", "path_length_m"):  # fmt: skip
        assert row[k] == saved[k], k


def test_the_readme_states_what_the_100_seed_rows_give():
    """The README's comparison bullets, figure by figure, from the saved rows."""
    readme = " ".join((Path(__file__).resolve().parents[1] / "README.md").read_text().split())
    data = _hundred_rows("baselines")

    def per(method, key):
        return [np.mean([r[key] for (m, _), r in rows.items() if m == method])
                for rows in data.values()]  # fmt: skip

    assert min(per("proposed", "los_fraction_exact")) >= 0.995
    assert max(per("proposed", "collisions")) == 0 and max(per("proposed", "stalled")) == 0
    assert (
        "keeps LOS on ≥ 99.5 % of the steps in every set-up and never collides or stalls" in readme
    )
    ok = [100 * v for v in per("apf", "reached")]
    assert f"stalls in local minima ({min(ok):.0f}–{max(ok):.0f} % success)" in readme
    dwa, vo = ([100 * v for v in per(m, "los_fraction_exact")] for m in ("dwa", "vo"))
    assert max(per("dwa", "collisions")) == 0 and max(per("vo", "collisions")) == 0
    assert (f"never collide, but keep LOS on {min(dwa):.0f}–{max(dwa):.0f} % and "
            f"{min(vo):.0f}–{max(vo):.0f} % of the steps") in readme  # fmt: skip
    abl = _hundred_rows("ablations")[("dense", "forward")]
    steps = {m: np.mean([r["steps"] for (mm, _), r in abl.items() if mm == m])
             for m in ("proposed", "no_los_mod")}  # fmt: skip
    more = 100 * (steps["no_los_mod"] / steps["proposed"] - 1)
    assert (f"takes {more:.0f} % more steps (dense `forward`, {steps['no_los_mod']:.0f} against "
            f"{steps['proposed']:.0f}") in readme  # fmt: skip
