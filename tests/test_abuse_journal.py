"""Issue 16's findings on journals and study folders, one test each (they failed before the fix).

Two writers on one journal, two default runs in one folder, a study folder taking another
scenario, a comparison of a subset rewriting the folder's tables, and journal rows edited by
hand. Command lines run in process through ``main([...])`` with tiny settings, or as two real
processes where the finding is about two at once.
"""

import csv
import json
import logging
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from mjlos.core.missions import MISSIONS
from mjlos.core.scenarios import scenario
from mjlos.experiments.compare import TIMING_KEYS, Sweep, run_sweep
from mjlos.experiments.study import RunOptions, default_folder
from mjlos.tools.cli import main
from tests.helpers import default_sigint, one_line_error

fcntl = pytest.importorskip("fcntl")  # the journal's lock is POSIX's

MJLOS = [sys.executable, "-m", "mjlos.tools.cli"]
STUDY = ["rollout", "--max-steps", "3"]


def snapshot(folder: Path) -> dict:
    """Every file of ``folder`` and its bytes."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def journal(folder: Path, name: str = "results.jsonl") -> list[dict]:
    return [json.loads(x) for x in (folder / name).read_text().splitlines() if x.strip()]


def rewrite(folder: Path, rows: list[dict]) -> None:
    (folder / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


def csv_rows(folder: Path) -> list[dict]:
    with (folder / "rows.csv").open() as fh:
        return list(csv.DictReader(fh))


def untimed(rows):
    return [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in rows]


def warnings_of(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    """Default folders (``runs/...``) land here, not in the repository."""
    monkeypatch.chdir(tmp_path)


# --- finding 2: two studies writing one journal ------------------------------------------------
def test_a_study_refuses_a_journal_another_study_holds(tmp_path, capsys):
    out = tmp_path / "s"
    assert main([*STUDY, "--seeds", "0-1", "--out", str(out)]) == 0
    before = snapshot(out)
    capsys.readouterr()
    with (out / "results.jsonl").open("a") as other:
        fcntl.flock(other.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)  # a study still running there
        assert main([*STUDY, "--seeds", "0-3", "--out", str(out)]) == 2
    one_line_error(capsys, f"--out {out}: another study is writing to its results.jsonl")
    assert snapshot(out) == before
    assert main([*STUDY, "--seeds", "0-3", "--out", str(out)]) == 0  # once it is done
    assert [r["seed"] for r in journal(out)] == [0, 1, 2, 3]


def test_two_studies_at_once_never_run_a_seed_twice(tmp_path):
    first = subprocess.Popen(
        [*MJLOS, "rollout", "--seeds", "0-1000", "--max-steps", "300", "--out", "s"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path, text=True,
        preexec_fn=default_sigint,
    )  # fmt: skip
    try:
        lines = [first.stdout.readline() for _ in range(3)]  # title, header, first row
        assert lines[2].split()[0] == "0", lines
        second = subprocess.run(
            [*MJLOS, "rollout", "--seeds", "0-2", "--max-steps", "300", "--out", "s"],
            capture_output=True, text=True, cwd=tmp_path, timeout=300,
        )  # fmt: skip
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=300)
    assert second.returncode == 2, second.stdout
    err = second.stderr.strip()
    assert err == (
        "mjlos rollout: error: --out s: another study is writing to its results.jsonl; wait for "
        "it or use another --out folder"
    )
    seeds = [r["seed"] for r in journal(tmp_path / "s")]
    assert seeds and len(seeds) == len(set(seeds))


# --- finding 3: two default runs sharing a folder ----------------------------------------------
def test_a_default_folder_is_claimed_before_its_run_finishes(capsys):
    world = scenario("plain", "dense", 0, MISSIONS["forward"])[0]  # the command line's default
    a = RunOptions(fidelity="rollout", max_steps=300, config=MISSIONS["forward"].config())
    mine = default_folder(world, a, "dense_s0")  # run A has started, nothing written yet
    assert mine == Path("runs/dense_s0_proposed_rollout")
    assert main(["rollout", "--max-steps", "301"]) == 0  # run B meanwhile
    assert "wrote runs/dense_s0_proposed_rollout-2/" in capsys.readouterr().out
    assert main(["rollout", "--max-steps", "300"]) == 0  # run A's own write, and its rerun
    assert main(["rollout", "--max-steps", "300"]) == 0
    assert capsys.readouterr().out.count("wrote runs/dense_s0_proposed_rollout/") == 2
    limits = {
        p.name: json.loads((p / "metrics.json").read_text())["options"]["max_steps"]
        for p in Path("runs").iterdir()
    }
    assert limits == {"dense_s0_proposed_rollout": 300, "dense_s0_proposed_rollout-2": 301}


def test_two_default_runs_at_once_keep_both_results(tmp_path):
    procs = [
        subprocess.Popen([*MJLOS, "rollout", "--max-steps", n], cwd=tmp_path,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for n in ("300", "301")
    ]  # fmt: skip
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    limits = sorted(
        json.loads((p / "metrics.json").read_text())["options"]["max_steps"]
        for p in (tmp_path / "runs").iterdir()
    )
    assert limits == [300, 301]


# --- finding 4: a study folder taking another scenario -----------------------------------------
@pytest.mark.parametrize(
    "change,named",
    [
        (["--preset", "sparse"], "preset 'dense' there, 'sparse' now"),
        (["--kind", "nlos_start"], "kind 'plain' there, 'nlos_start' now"),
        (
            ["--mission", "fig8", "--lead", "10", "--altitude", "20"],
            "mission.start_ahead 5.0 there, 15.0 now",
        ),
        (["--noise", "0.5"], "noise 0.0 there, 0.5 now"),
    ],
)
def test_new_seeds_of_another_scenario_are_refused(tmp_path, capsys, change, named):
    out = tmp_path / "s"
    assert main([*STUDY, "--seeds", "0-1", "--out", str(out)]) == 0
    before = snapshot(out)
    capsys.readouterr()
    assert main([*STUDY, "--seeds", "40-42", *change, "--out", str(out)]) == 2
    one_line_error(capsys, f"{out}: the study there was run with other options", named,
                   "use another --out folder")  # fmt: skip
    assert snapshot(out) == before
    assert main([*STUDY, "--seeds", "0-1", "--out", str(out)]) == 0  # the study still resumes
    assert "2 of 2 rows kept" in capsys.readouterr().out


def test_the_study_record_holds_everything_that_defines_the_study(tmp_path):
    out = tmp_path / "s"
    argv = [*STUDY, "--seeds", "0", "--preset", "sparse", "--kind", "nlos_start", "--lead", "12",
            "--altitude", "25", "--noise", "0.25", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    rec = json.loads((out / "study.json").read_text())
    assert rec["scenario"] == {
        "preset": "sparse", "kind": "nlos_start",
        "mission": {"lead": 12.0, "altitude": 25.0, "start_ahead": 5.0},
    }  # fmt: skip
    o = rec["options"]
    assert [o[k] for k in ("method", "fidelity", "max_steps", "noise")] == [
        "proposed",
        "rollout",
        3,
        0.25,
    ]
    assert (o["config"]["lead"], o["config"]["altitude"]) == (12.0, 25.0)


def test_a_study_recorded_before_the_scenario_was_still_resumes(tmp_path, capsys):
    out = tmp_path / "s"
    assert main([*STUDY, "--seeds", "0-1", "--out", str(out)]) == 0
    rec = json.loads((out / "study.json").read_text())
    old = {"format": "mjlos.study/1", "options": rec["options"]}
    (out / "study.json").write_text(json.dumps(old))
    capsys.readouterr()
    assert main([*STUDY, "--seeds", "0-1", "--out", str(out)]) == 0
    assert "2 of 2 rows kept" in capsys.readouterr().out
    assert json.loads((out / "study.json").read_text()) == rec  # brought up to date
    (out / "study.json").write_text(json.dumps(old))  # its rows are checked against the scenario
    assert main([*STUDY, "--seeds", "0-1", "--preset", "sparse", "--out", str(out)]) == 2
    one_line_error(capsys, "seed 0 was run in another scenario")


# --- finding 5: a comparison of a subset -------------------------------------------------------
def test_a_comparison_of_fewer_seeds_or_methods_keeps_the_folder_whole(tmp_path, capsys):
    out = tmp_path / "ref"
    base = ["compare", "--max-steps", "20", "--no-progress", "--out", str(out)]
    assert main([*base, "--seeds", "0-3", "--methods", "proposed,paper"]) == 0
    files = {n: (out / n).read_bytes() for n in ("rows.csv", "summary.md")}
    capsys.readouterr()
    assert main([*base, "--seeds", "0-1", "--methods", "proposed"]) == 0
    printed = capsys.readouterr().out
    assert {n: (out / n).read_bytes() for n in files} == files  # nothing computed disappears
    assert "seeds 0–3 (4)" in (out / "summary.md").read_text()
    assert "seeds 0–1 (2)" in printed  # what this invocation covers ...
    assert "| paper |" not in printed
    assert (
        f"{out}/{{rows.csv, summary.md, summary.json}} cover all 8 runs of the folder: methods "
        "proposed, paper; seeds 0–3 (4)"
    ) in printed  # ... and what the folder's files cover
    s = json.loads((out / "summary.json").read_text())
    assert s["setup"]["seeds"] == [0, 1, 2, 3] and s["setup"]["methods"] == ["proposed", "paper"]


# --- finding 6: rows trusted as written ---------------------------------------------------------
def test_a_comparison_drops_rows_edited_in_its_journal(tmp_path, caplog):
    sweep = Sweep(seeds=(0, 1), methods=("proposed",), max_steps=20)
    first = run_sweep(sweep, tmp_path)
    rows = journal(tmp_path)
    rows[0]["method"] = "../../evil"  # run_key left as it was
    rows[1]["seed"] = 7
    rewrite(tmp_path, rows)
    caplog.clear()
    res = run_sweep(sweep, tmp_path)
    assert (res.kept, res.ran) == (0, 2)
    assert untimed(res.rows) == untimed(first.rows)
    pairs = {(r["method"], r["seed"]) for r in csv_rows(tmp_path)}
    assert pairs == {("proposed", "0"), ("proposed", "1")}
    assert "evil" not in (tmp_path / "rows.csv").read_text()
    (line,) = warnings_of(caplog)
    assert "2 rows dropped" in line and "unknown method '../../evil'" in line
    assert "line 2: its world_key is not that of seed 7 (edited?)" in line


def test_a_comparison_drops_a_row_of_another_preset(tmp_path, caplog):
    sweep = Sweep(seeds=(0,), methods=("proposed",), max_steps=20)
    run_sweep(sweep, tmp_path)
    rows = journal(tmp_path)
    rows[0]["preset"] = "sparse"
    rewrite(tmp_path, rows)
    caplog.clear()
    assert run_sweep(sweep, tmp_path).ran == 1
    assert "preset 'sparse', expected 'dense'" in warnings_of(caplog)[0]


def test_a_study_drops_rows_edited_in_its_journal(tmp_path, capsys, caplog):
    out = tmp_path / "s"
    assert main([*STUDY, "--seeds", "0-2", "--out", str(out), "--json"]) == 0
    fresh = {r["seed"]: r for r in json.loads(capsys.readouterr().out)}
    rows = journal(out)
    rows[0]["method"] = "paper"
    rows[1]["seed"] = 7
    rows[2]["method"] = "../../evil"
    rewrite(out, rows)
    caplog.clear()
    assert main([*STUDY, "--seeds", "0-2,7", "--out", str(out), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert [(r["seed"], r["method"]) for r in got] == [(s, "proposed") for s in (0, 1, 2, 7)]
    for r in got[:3]:
        assert untimed([r]) == untimed([fresh[r["seed"]]])
    (line,) = warnings_of(caplog)
    assert "3 rows dropped" in line and "their seeds run again" in line
    assert "unknown method '../../evil'" in line and "method 'paper'" in line


def test_a_journal_holding_every_seed_twice_resumes_without_a_warning(tmp_path, capsys, caplog):
    out = tmp_path / "s"
    assert main([*STUDY, "--seeds", "0-1", "--out", str(out)]) == 0
    rewrite(out, journal(out) * 2)  # what two studies at once left before the lock
    capsys.readouterr()
    caplog.clear()
    assert main([*STUDY, "--seeds", "0-1", "--out", str(out)]) == 0
    assert "2 of 2 rows kept" in capsys.readouterr().out and warnings_of(caplog) == []


def test_a_row_cut_short_is_one_warning_and_its_journal_untouched_until_a_row_is_added(
    tmp_path, caplog
):
    out = tmp_path / "s"
    assert main([*STUDY, "--seeds", "0-1", "--out", str(out)]) == 0
    path = out / "results.jsonl"
    path.write_bytes(path.read_bytes() + b'{"seed": 2, "tr')
    before = path.read_bytes()
    caplog.clear()
    assert main([*STUDY, "--seeds", "0-1", "--out", str(out)]) == 0  # nothing to add
    assert path.read_bytes() == before
    (line,) = warnings_of(caplog)
    assert "1 row dropped" in line and "line 3: not a JSON row" in line
    assert main([*STUDY, "--seeds", "0-2", "--out", str(out)]) == 0
    after = path.read_bytes()
    assert after.startswith(before + b"\n")  # the cut line closed before the new row
    assert [json.loads(x)["seed"] for x in after.splitlines()[3:]] == [2]


# --- soak: the same journal ---------------------------------------------------------------------
def test_the_soak_journal_is_locked_and_repaired(tmp_path, capsys):
    path = tmp_path / "soak.jsonl"
    path.write_bytes(b'{"seed": 9, "cut sho')  # an interrupted soak
    argv = ["soak", "--seeds", "0", "--presets", "sparse", "--kinds", "plain", "--jobs", "1",
            "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    lines = path.read_bytes().split(b"\n")
    assert lines[0] == b'{"seed": 9, "cut sho' and json.loads(lines[1])["seed"] == 0
    before = path.read_bytes()
    capsys.readouterr()
    with path.open("a") as other:
        fcntl.flock(other.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        assert main(argv) == 2
    one_line_error(capsys, f"--out {tmp_path}: another soak is writing to its soak.jsonl")
    assert path.read_bytes() == before
