"""``mjlos reproduce``: each experiment runs, prints ours beside the paper's values, and says
what it chose where the paper is silent."""

import json

import numpy as np
import pytest

from mjlos.core.missions import MISSIONS
from mjlos.experiments import reproduce as rp
from mjlos.experiments.methods import METHODS
from mjlos.tools.cli import main


def test_table2_gives_the_paper_back(capsys):
    assert main(["reproduce", "table2"]) == 0
    out = capsys.readouterr().out
    assert "1.560 (1.56)" in out and "max |ours − Table 2|" in out
    r = rp.table2()
    assert r["max_abs_diff"] < 1e-9
    assert r["rows"][0]["v_uav"][0] == pytest.approx(1.27 * 2.5)  # λ_u1(0) × cruise


def test_table1_turning_points_and_many_seeds(capsys):
    assert main(["reproduce", "table1", "--seeds", "0-1", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    for v in ("uav", "ugv"):
        turns = r["single"]["turns"][v]
        assert len(turns) == 6 and [t["step"] for t in turns] == sorted(t["step"] for t in turns)
        for t in turns:
            assert t["v_mod"] <= (10.0 if v == "uav" else 8.0) + 1e-9  # the efficacy limits
            assert t["change_pct"] == pytest.approx(100 * (t["v_mod"] / t["v_init"] - 1))
        assert r["many"][v]["turns"] == 12 and r["many"][v]["seeds"] == 2
    assert r["paper_summary"]["uav"]["decelerating"] == 1.0
    assert r["paper_summary"]["uav"]["mean_change_pct"] == pytest.approx(-32.0, abs=0.1)
    cfg = rp.efficacy_config()
    assert (cfg.reference, cfg.v_max_u, cfg.v_max_v, cfg.cruise_u) == ("centroid", 10.0, 8.0, 10.0)


def test_table4_reports_missing_methods_and_runs_the_rest(tmp_path, capsys, monkeypatch):
    """Every baseline is registered, so one is taken out here: it is reported missing, never
    faked, and the others run."""
    monkeypatch.delitem(METHODS, "vo")
    out = tmp_path / "t4"
    assert main(["reproduce", "table4", "--seeds", "0-2", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| Proposed |" in text and "(275.22)" in text and "(462)" in text
    assert rp.TABLE4_METHODS["vo"] in text and "missing (" in text
    r = rp.table4(out, seeds=range(3))  # the same sweep folder: every run kept
    assert r["missing"] == ["vo"]
    assert r["many"]["proposed"]["steps"]["n"] == 3
    assert all(r["many"][m]["steps"]["n"] == 3 for m in ("apf", "dwa"))
    assert (out / "rows.csv").exists()


def test_table5_anchor_counts(capsys):
    assert main(["reproduce", "table5", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    assert "| N_a/2 | 3 |" in out and "| 2N_a | 10 |" in out and "(6.581)" in out
    cfg = rp.anchor_config(10)
    assert len(cfg.anchors) == 10 and cfg.eigen_design == "eq35"
    assert rp.anchor_config(5).anchors == (0.0, 0.2, 0.5, 0.8, 0.99)


def test_fig6_draws(tmp_path, capsys):
    path = tmp_path / "fig6.png"
    assert main(["reproduce", "fig6", "--out", str(path)]) == 0
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "wrote" in capsys.readouterr().out


def test_bad_input(capsys):
    with pytest.raises(SystemExit) as e:
        main(["reproduce", "table9"])  # argparse's own usage error
    assert e.value.code == 2
    assert main(["reproduce", "table5", "--repeat", "0"]) == 2
    err = capsys.readouterr().err
    assert "--repeat: expected an integer >= 1" in err


def test_paper_tables_are_consistent():
    # Table 4's C_m is 1000 T_exec / L
    for name, (t, _step, cm, length, *_rest) in rp.PAPER_TABLE4.items():
        assert 1000 * t / length == pytest.approx(cm, rel=0.01), name
    for rows in rp.PAPER_TABLE1.values():
        for _turn, _step, _pos, v0, v1, pct in rows:
            assert abs(100 * (v1 / v0 - 1)) == pytest.approx(pct, abs=0.11)
    assert np.all(rp.PAPER_TABLE2_VELOCITY[:, 0] > 0)


def test_table1_figures_are_what_docs_compare_md_says(capsys):
    """docs/compare.md's Table 1 figures (locked versions): seed 0's ‖M^LOS f‖/‖f‖ at the turns,
    and over seeds 0-19 the share of the UAV's turns where its command is slower than its field
    and the mean changes, each to the digits stated."""
    assert main(["reproduce", "table1", "--seeds", "0-19", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    gains = {v: [t["los_gain"] for t in r["single"]["turns"][v]] for v in ("uav", "ugv")}
    assert (round(min(gains["uav"]), 2), round(max(gains["uav"]), 2)) == (1.31, 1.52)
    assert (round(min(gains["ugv"]), 2), round(max(gains["ugv"]), 2)) == (1.19, 1.44)
    u, g = r["many"]["uav"], r["many"]["ugv"]
    assert u["turns"] == g["turns"] == 120
    dec = u["decelerating"]
    assert [round(100 * dec[k]) for k in ("value", "lo", "hi")] == [84, 77, 90]
    ch = u["change_pct"]
    assert [round(ch[k]) for k in ("value", "lo", "hi")] == [-25, -35, -16]
    assert [round(g["change_pct"][k]) for k in ("value", "lo", "hi")] == [44, 42, 46]
    assert g["decelerating"]["value"] == 0.0


def test_table4_doc_figures_are_the_saved_rows():
    """docs/compare.md's Table 4 (dense fig7, seeds 0-19): path, smoothness, steps, success and
    LOS of each method equal the means of the rows saved in docs/data/table4.jsonl to the digits
    the doc states (the timing columns are one run's, not pinned); one row reruns bit for bit."""
    import re
    from pathlib import Path

    from mjlos.experiments.docdata import read_rows
    from mjlos.experiments.study import run_job

    root = Path(__file__).resolve().parents[1]
    rows = read_rows(root / "docs" / "data" / "table4.jsonl")
    doc = (root / "docs" / "compare.md").read_text()
    names = {"proposed": "proposed", "apf": "APF-LOS", "dwa": "DWA-LOS", "vo": "VO-LOS"}

    def close(stated: str, value: float) -> bool:  # within half a unit of the last digit stated
        d = len(stated.split(".")[1]) if "." in stated else 0
        return abs(float(stated) - value) <= 0.5 * 10**-d + 1e-9

    for m, label in names.items():
        mine = [r for (mm, _), r in rows.items() if mm == m]
        assert len(mine) == 20
        line = re.search(rf"^  \| {re.escape(label)} \| .*$", doc, flags=re.M).group(0)
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        path, smooth, steps, success, los = cells[3], cells[4], cells[5], cells[6], cells[7]
        mean = {
            k: float(np.mean([r[k] for r in mine]))
            for k in mine[0]
            if k not in ("method", "run_key")
        }.get
        assert close(path.split()[0], mean("path_length_m")), (m, path)
        u, g = smooth.split(" (")[0].split(" / ")
        assert close(u, mean("smoothness_deg_uav")) and close(g, mean("smoothness_deg_ugv")), m
        assert close(steps.split()[0], mean("steps")), (m, steps)
        assert close(success.rstrip(" %"), 100 * mean("reached")), (m, success)
        assert close(los.rstrip(" %"), 100 * mean("los_fraction_exact")), (m, los)
    # one of them again, through the sweep reproduce table4 runs
    from mjlos.experiments.compare import Sweep

    job = Sweep(preset="dense", seeds=(3,), methods=("dwa",), mission=MISSIONS["fig7"]).jobs()[0]
    row, saved = run_job(job), rows[("dwa", 3)]
    for k in ("run_key", "steps", "los_fraction_exact", "path_length_m", "smoothness_deg_uav"):
        assert row[k] == saved[k], k
