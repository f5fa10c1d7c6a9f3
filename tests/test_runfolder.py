"""The run folder's one writer and reader, the journal read once, the folder records' one format."""

import io
import json
import os

import numpy as np
import pytest

from mjlos.core.missions import MISSIONS
from mjlos.core.world import sample_world
from mjlos.errors import InputError
from mjlos.experiments import journal, runfolder
from mjlos.experiments.compare import Sweep, run_sweep
from mjlos.experiments.journal import NOW, THERE_NOW, Journal, describe, differences
from mjlos.experiments.study import RunOptions, run, save
from mjlos.viz import demo


def _files(folder):
    return sorted(p.name for p in folder.iterdir())


def test_save_and_demo_write_one_format_that_load_run_reads_back(tmp_path):
    world = sample_world("dense", 0)
    ep = run(world, RunOptions(fidelity="rollout", max_steps=5))
    saved = runfolder.load_run(save(ep, tmp_path / "saved"))
    assert _files(tmp_path / "saved") == ["metrics.json", "scenario.json", "trajectory.npz"]
    assert saved.world.to_json() == world.to_json() and saved.steps == 5
    assert np.array_equal(saved.arrays["x_u"], ep.trajectory.x_u)
    assert saved.metrics["run_key"] == ep.metrics["run_key"]
    arrays = demo.straight_run(world, 4)
    made = runfolder.load_run(demo.write_run(tmp_path / "demo", world, arrays, {"method": "x"}))
    assert _files(tmp_path / "demo") == ["metrics.json", "scenario.json", "trajectory.npz"]
    assert made.metrics == {"seed": 0, "preset": "dense", "steps": 4, "method": "x"}
    assert all(np.array_equal(made.arrays[k], np.asarray(v)) for k, v in arrays.items())
    text = (tmp_path / "demo" / "metrics.json").read_text()
    assert text.endswith("}\n") and "NaN" not in text  # strict JSON, as save() writes it


def test_write_run_writes_the_metrics_last_and_leaves_no_temporary_file(tmp_path, monkeypatch):
    order = []
    for name in ("atomic_savez", "atomic_write_json", "atomic_write_text"):
        real = getattr(runfolder, name)

        def spy(path, *a, _real=real, **k):
            order.append(os.path.basename(path))
            return _real(path, *a, **k)

        monkeypatch.setattr(runfolder, name, spy)
    world = sample_world("sparse", 1)
    runfolder.write_run(tmp_path, world, demo.straight_run(world, 3), {"x": 1}, "<mujoco/>")
    assert order == ["world.xml", "trajectory.npz", "metrics.json"]
    assert _files(tmp_path) == ["metrics.json", "scenario.json", "trajectory.npz", "world.xml"]


def _opens(monkeypatch, path):
    """The modes in which ``path`` gets opened from now on (``os.open`` flags, ``io.open`` modes)."""
    seen = []
    for module in (os, io):
        real = module.open

        def counting(file, mode, *a, _real=real, **k):
            if not isinstance(file, int) and os.fspath(file) == os.fspath(path):
                seen.append(mode)
            return _real(file, mode, *a, **k)

        monkeypatch.setattr(module, "open", counting)
    return seen


def test_a_resumed_sweep_opens_and_reads_its_journal_once(tmp_path, monkeypatch):
    sweep = Sweep(seeds=(0, 1), max_steps=8)
    run_sweep(sweep, tmp_path)
    opened = _opens(monkeypatch, tmp_path / "results.jsonl")
    run_sweep(Sweep(seeds=(0, 1, 2), max_steps=8), tmp_path)
    assert len(opened) == 1, opened  # the journal's own handle, which it also reads through
    rows = [json.loads(x) for x in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert [r["seed"] for r in rows] == [0, 1, 2]


def test_a_journal_cut_short_is_closed_through_its_own_handle(tmp_path):
    path = tmp_path / "results.jsonl"
    path.write_bytes(b'{"seed": 0}\n{"seed": 1, "cut')
    with Journal(path, "study") as j:
        assert [v for _, v in j.lines()] == [{"seed": 0}, None]
        j.append({"seed": 2})
    with Journal(path, "soak") as j:  # appended without reading it first
        j.append({"seed": 3})
    assert path.read_bytes().splitlines()[2:] == [b'{"seed": 2}', b'{"seed": 3}']


def test_a_sweep_folder_of_the_old_record_layout_resumes_and_is_brought_up_to_date(tmp_path):
    sweep = Sweep(seeds=(0, 1), max_steps=8, mission=MISSIONS["fig8"])
    run_sweep(sweep, tmp_path)
    rec = json.loads((tmp_path / "sweep.json").read_text())
    assert rec == sweep.manifest() and rec["format"] == "mjlos.sweep/2"
    old = {"format": "mjlos.compare/1", **rec["scenario"], "options": rec["options"]}
    (tmp_path / "sweep.json").write_text(json.dumps(old))
    res = run_sweep(sweep, tmp_path)
    assert (res.kept, res.ran, res.dropped) == (2, 0, 0)
    assert json.loads((tmp_path / "sweep.json").read_text()) == sweep.manifest()
    (tmp_path / "sweep.json").write_text(json.dumps({**old, "kind": "noisy"}))
    with pytest.raises(InputError, match=r"kind='noisy' \(now 'plain'\)"):
        run_sweep(sweep, tmp_path)


def test_study_and_sweep_records_share_one_layout():
    sweep = Sweep(seeds=(0,), max_steps=8).manifest()
    assert list(sweep) == ["format", "options", "scenario"]
    assert set(sweep["scenario"]) == {"preset", "kind", "mission"}
    assert "method" not in sweep["options"]  # a sweep holds many methods
    study = journal.folder_record("mjlos.study/2", {"method": "proposed"}, {"preset": "dense"})
    assert list(study) == list(sweep)


def test_one_renderer_of_differences():
    diff = differences({"a": 1, "c": {"d": 2}, "e": 5, "f": 6}, {"a": 2, "b": 3, "c": {"d": 4}})
    assert describe(diff[:2]) == "a 1 there, 2 now, b '(absent)' there, 3 now"
    assert (
        describe(diff, NOW, shown=3)
        == "a=1 (now 2), b='(absent)' (now 3), c.d=2 (now 4) and 2 more"
    )
    assert describe(diff[:1], THERE_NOW) == "a 1 there, 2 now"


def test_a_noisy_run_records_the_buffer_it_ran_with(tmp_path):
    """The saved config is the one the method ran with: noise widens the buffer by 3σ."""
    import json

    from mjlos.core.missions import get_mission
    from mjlos.core.scenarios import noise_buffer
    from mjlos.experiments.study import RunOptions, run, save

    m = get_mission("forward")
    opts = RunOptions(fidelity="rollout", max_steps=3, config=m.config(), noise=0.1)
    save(run(m.world("dense", 0), opts), tmp_path / "r")
    saved = json.loads((tmp_path / "r" / "metrics.json").read_text())["config"]
    assert saved["buffer"] == m.config().buffer + noise_buffer(0.1)
