"""Issue 16's findings on output paths and run folders read back, one test each (they failed
before the fix): no output option writes over an input, a file of the run folder or another
output; a failed write is one line and leaves no file; a damaged or code-bearing run folder is
refused, naming the file.

A read-only mount and a full disk are simulated where ``mjlos.io`` makes its temporary files:
the read-only one refuses them, the full one hands out ``/dev/full`` (so ffmpeg and Rerun's bytes
really fail to land, as on a full disk).
"""

import errno
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

import mjlos.io
from mjlos.core.missions import get_mission
from mjlos.core.scenarios import KINDS, scenario
from mjlos.experiments.runfolder import RUN_FILES, check_world_xml
from mjlos.sim import mjcf
from mjlos.tools.cli import main
from tests.helpers import one_line_error


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    """A run that should have been refused writes its default folder here, not in the repo."""
    monkeypatch.chdir(tmp_path)


@pytest.fixture(scope="module")
def made_run(tmp_path_factory) -> Path:
    """A finished rollout run folder (made once; copy it before damaging it)."""
    folder = tmp_path_factory.mktemp("made") / "run"
    assert main(["rollout", "--max-steps", "4", "--out", str(folder)]) == 0
    return folder


@pytest.fixture
def run_dir(made_run, tmp_path) -> Path:
    folder = tmp_path / "run"
    shutil.copytree(made_run, folder)
    return folder


def _read_only(path, suffix=".tmp"):
    raise OSError(errno.EROFS, os.strerror(errno.EROFS))


@pytest.fixture
def full_disk(monkeypatch):
    """Every temporary file ``mjlos.io`` makes is ``/dev/full`` under its name."""
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full here")
    real = mjlos.io._temp_beside

    def full(path, suffix=".tmp"):
        fd, tmp = real(path, suffix)
        os.close(fd)
        os.unlink(tmp)
        os.symlink("/dev/full", tmp)
        return os.open(tmp, os.O_WRONLY), tmp

    monkeypatch.setattr(mjlos.io, "_temp_beside", full)


# --- 1. an output never writes over an input, a run file or another output ------------------
def test_run_save_over_the_input_scenario_is_refused(run_dir, tmp_path, capsys):
    src = tmp_path / "my.json"
    shutil.copy(run_dir / "scenario.json", src)
    before = src.read_bytes()
    argv = ["rollout", "--scenario", str(src), "--max-steps", "2", "--out", str(tmp_path / "o")]
    assert main([*argv, "--save", str(src)]) == 2
    one_line_error(capsys, "--save", repr(str(src)), "the input scenario")
    assert src.read_bytes() == before and not (tmp_path / "o").exists()


@pytest.mark.parametrize("name", RUN_FILES)
def test_run_save_or_video_over_a_file_of_its_own_run_folder_is_refused(name, tmp_path, capsys):
    out = tmp_path / "o2"
    for option in ("--save", "--video"):
        assert (
            main(["rollout", "--max-steps", "2", "--out", str(out), option, str(out / name)]) == 2
        )
        one_line_error(capsys, option, f"{name} of the run folder")
        assert not out.exists()


def test_run_default_folder_files_are_protected_too(capsys):
    assert main(["rollout", "--max-steps", "2"]) == 0
    folder = Path("runs/dense_s0_proposed_rollout")
    before = snapshot(folder)
    capsys.readouterr()
    assert main(["rollout", "--max-steps", "2", "--save", str(folder / "metrics.json")]) == 2
    one_line_error(capsys, "--save: expected a .rrd file")
    Path("x.rrd").symlink_to(folder / "metrics.json")  # the folder is known only once claimed
    assert main(["rollout", "--max-steps", "2", "--save", "x.rrd"]) == 2
    one_line_error(capsys, "--save", "metrics.json of the run folder")
    assert snapshot(folder) == before


# Each tool that reads a run folder, with the output option it writes.
READERS = {
    "replay": lambda run, out: ["replay", str(run), "--save", str(out)],
    "video": lambda run, out: ["video", str(run), "--out", str(out), "--quiet"],
    "video --frame": lambda run, out: ["video", str(run), "--frame", "0", "--out", str(out)],
    "figure": lambda run, out: ["figure", "topview", str(run), "--out", str(out)],
    "view --web": lambda run, out: ["view", "--web", str(run), "--screenshot", str(out)],
}


@pytest.mark.parametrize("tool", READERS)
@pytest.mark.parametrize("name", RUN_FILES)
def test_tools_never_write_over_the_run_folder_they_read(run_dir, tool, name, capsys):
    before = snapshot(run_dir)
    assert main(READERS[tool](run_dir, run_dir / name)) == 2
    one_line_error(capsys, "would write over", f"{name} of")
    assert snapshot(run_dir) == before


@pytest.mark.parametrize("tool", READERS)
def test_a_link_to_a_run_file_is_the_run_file(run_dir, tmp_path, tool, capsys):
    suffix = {"replay": ".rrd", "video": ".mp4"}.get(tool, ".png")
    for i, make in enumerate((os.symlink, os.link)):
        link = tmp_path / f"link{i}{suffix}"
        make(run_dir / "metrics.json", link)
        before = snapshot(run_dir)
        assert main(READERS[tool](run_dir, link)) == 2
        one_line_error(capsys, "would write over metrics.json of")
        assert snapshot(run_dir) == before


@pytest.mark.parametrize("tool", READERS)
def test_an_output_that_is_a_folder_is_refused(run_dir, tmp_path, tool, capsys):
    folder = tmp_path / "somewhere.rrd"
    folder.mkdir()
    assert main(READERS[tool](run_dir, folder)) == 2
    one_line_error(capsys, repr(str(folder)), "is a folder")
    assert os.listdir(folder) == []


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--save", "x.txt"], "--save: expected a .rrd file, got 'x.txt'"),
        (["--save", ""], "--save: expected a .rrd file, got ''"),
        (["--video", "x.avi"], "--video: expected a .mp4 file, got 'x.avi'"),
        (["--video", "/nonexist/x.mp4"], "--video: folder '/nonexist' does not exist"),
        (["--save", "/nonexist/x.rrd"], "--save: folder '/nonexist' does not exist"),
        (["--out", "x.rrd", "--save", "x.rrd"], "would write over the run folder 'x.rrd'"),
        (["--save", "x.rrd", "--spawn"], "--save: one Rerun sink at a time"),
    ],
)
def test_run_output_options_are_checked_before_the_run(argv, needle, capsys):
    assert main(["rollout", "--max-steps", "2", *argv]) == 2
    one_line_error(capsys, needle)
    assert not Path("runs").exists() and not Path("x.rrd").exists()


def test_run_save_and_video_are_not_the_same_file(tmp_path, capsys):
    rec, video = tmp_path / "r.rrd", tmp_path / "v.mp4"
    rec.write_bytes(b"old")
    video.symlink_to(rec)
    assert main(["rollout", "--max-steps", "2", "--save", str(rec), "--video", str(video)]) == 2
    one_line_error(capsys, "--video", "would write over the --save recording")
    assert rec.read_bytes() == b"old"


def test_save_and_video_into_the_run_folder_it_makes_still_work(tmp_path, capsys):
    out = tmp_path / "new"
    argv = ["rollout", "--max-steps", "3", "--out", str(out), "--save", str(out / "r.rrd"),
            "--video", str(out / "v.mp4"), "--video-size", "160x120"]  # fmt: skip
    assert main(argv) == 0
    assert {"r.rrd", "v.mp4", "metrics.json"} <= set(os.listdir(out))
    assert (out / "r.rrd").read_bytes()[:4] == b"RRF2"
    assert (out / "v.mp4").stat().st_mode & 0o044  # not mkstemp's 0600


# --- 11. a failed write is one line, names the option, and leaves nothing behind --------------
@pytest.mark.parametrize("tool", ["replay", "video", "video --frame", "figure"])
def test_a_read_only_folder_is_one_line(run_dir, tmp_path, monkeypatch, tool, capsys):
    monkeypatch.setattr(mjlos.io, "_temp_beside", _read_only)
    out = tmp_path / "ro" / {"replay": "x.rrd", "video": "x.mp4"}.get(tool, "x.png")
    out.parent.mkdir()
    assert main(READERS[tool](run_dir, out)) == 2
    option = "--save" if tool == "replay" else "--out"
    one_line_error(capsys, f"{option}: cannot write to {str(out.parent)!r} (Read-only file system)")
    assert os.listdir(out.parent) == []


def test_run_video_to_a_read_only_folder_is_one_line_before_the_run(monkeypatch, capsys):
    monkeypatch.setattr(mjlos.io, "_temp_beside", _read_only)
    os.mkdir("ro")
    assert main(["rollout", "--max-steps", "2", "--video", "ro/x.mp4"]) == 2
    one_line_error(capsys, "--video: cannot write to 'ro' (Read-only file system)")
    assert os.listdir("ro") == [] and not Path("runs").exists()


@pytest.mark.parametrize("tool", ["replay", "video", "video --frame", "figure"])
def test_a_full_disk_keeps_the_old_file_and_leaves_no_other(
    run_dir, tmp_path, full_disk, tool, capsys
):
    out = tmp_path / "full" / {"replay": "x.rrd", "video": "x.mp4"}.get(tool, "x.png")
    out.parent.mkdir()
    out.write_bytes(b"the previous one")
    assert main(READERS[tool](run_dir, out)) == 2
    option = "--save" if tool == "replay" else "--out"
    err = one_line_error(capsys, option, str(out), "cannot write")
    assert "No space left on device" in err or "disk full" in err
    assert os.listdir(out.parent) == [out.name] and out.read_bytes() == b"the previous one"


def test_run_save_and_video_on_a_full_disk(tmp_path, full_disk, capsys):
    """The episode's folder cannot be written either, so --save and --video are checked first:
    the error names the first file that failed, and nothing half-written is left."""
    argv = ["rollout", "--max-steps", "2", "--out", str(tmp_path / "o"),
            "--save", str(tmp_path / "r.rrd"), "--video", str(tmp_path / "v.mp4")]  # fmt: skip
    assert main(argv) == 2
    one_line_error(capsys, "scenario.json: cannot write (No space left on device)")
    assert sorted(os.listdir(tmp_path)) == ["o"] and os.listdir(tmp_path / "o") == []


def test_run_video_on_a_full_disk_names_video(tmp_path, monkeypatch, capsys):
    """Only the video's write fails (ffmpeg's file is /dev/full): one line naming --video."""
    real = mjlos.io._temp_beside

    def full_mp4(path, suffix=".tmp"):
        fd, tmp = real(path, suffix)
        if suffix == ".mp4":
            os.close(fd)
            os.unlink(tmp)
            os.symlink("/dev/full", tmp)
            fd = os.open(tmp, os.O_WRONLY)
        return fd, tmp

    monkeypatch.setattr(mjlos.io, "_temp_beside", full_mp4)
    video = tmp_path / "v.mp4"
    argv = [
        "rollout",
        "--max-steps",
        "2",
        "--out",
        str(tmp_path / "o"),
        "--video",
        str(video),
        "--video-size",
        "160x120",
        "--json",
    ]  # fmt: skip (--json: no progress bar)
    assert main(argv) == 2
    one_line_error(capsys, f"--video: {str(video)!r}: cannot write", "is the disk full?")
    assert sorted(os.listdir(tmp_path)) == ["o"]


DAMAGE = {
    "truncated trajectory.npz": (
        "trajectory.npz",
        lambda b: b[: len(b) // 2],
        "trajectory.npz: cannot read",
    ),
    "empty trajectory.npz": ("trajectory.npz", lambda b: b"", "trajectory.npz: cannot read"),
    "a bare .npy": ("trajectory.npz", lambda b: _npy(), "trajectory.npz: not an .npz archive"),
    "non-UTF-8 metrics.json": ("metrics.json", lambda b: b"\xff\xfe{}", "metrics.json: not UTF-8"),
    "deep metrics.json": ("metrics.json", lambda b: b"[" * 100_000, "metrics.json:"),
    "non-UTF-8 world.xml": (
        "world.xml",
        lambda b: b"<mujoco>\xff</mujoco>",
        "world.xml: not UTF-8",
    ),
    "bad world.xml": ("world.xml", lambda b: b"<mujoco><", "world.xml: not valid XML"),
}


def _npy() -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, np.zeros(3))
    return buf.getvalue()


@pytest.mark.parametrize("tool", READERS)
@pytest.mark.parametrize("damage", DAMAGE)
def test_a_damaged_run_folder_is_one_line_naming_the_file(run_dir, tmp_path, tool, damage, capsys):
    name, edit, needle = DAMAGE[damage]
    path = run_dir / name
    path.write_bytes(edit(path.read_bytes() if path.exists() else b""))
    out = tmp_path / {"replay": "x.rrd", "video": "x.mp4"}.get(tool, "x.png")
    assert main(READERS[tool](run_dir, out)) == 2
    one_line_error(capsys, str(run_dir), needle)
    assert not out.exists()


# --- 12. silently accepted: a world.xml that reads other files -------------------------------
@pytest.mark.parametrize(
    "xml,needle",
    [
        ('<mujoco><include file="../secret.xml"/></mujoco>', "<include file='../secret.xml'>"),
        (
            '<mujoco><asset><mesh name="m" file="/etc/passwd"/></asset></mujoco>',
            "<mesh file='/etc/passwd'>",
        ),
        ('<mujoco><compiler meshdir="/etc"/></mujoco>', "<compiler meshdir='/etc'>"),
        ('<mujoco><asset><hfield name="h" file="x.png"/></asset></mujoco>', "<hfield file="),
    ],
)
@pytest.mark.parametrize("tool", ["replay", "video"])
def test_a_world_xml_that_reads_other_files_is_refused(
    run_dir, tmp_path, xml, needle, tool, capsys
):
    (tmp_path / "secret.xml").write_text("<mujoco/>")
    (run_dir / "world.xml").write_text(xml)
    out = tmp_path / ("x.rrd" if tool == "replay" else "x.mp4")
    assert main(READERS[tool](run_dir, out)) == 2
    one_line_error(capsys, "world.xml", needle, "refused")
    assert not out.exists()


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("fidelity", ["kinematic", "dynamic"])
def test_our_own_world_xml_is_accepted(kind, fidelity):
    world = scenario(kind, "sparse", 3, get_mission("forward"))[0]
    xml = mjcf.to_xml(world, fidelity)
    assert check_world_xml(xml) == xml


def test_video_names_the_option_it_was_given(run_dir, tmp_path):
    from mjlos.viz.video import render_run

    with pytest.raises(ValueError, match=r"^--video: folder '/nonexist' does not exist"):
        render_run(run_dir, "/nonexist/x.mp4", option="--video")
    with pytest.raises(ValueError, match=r"^--out: expected a \.mp4 file"):
        render_run(run_dir, tmp_path / "x.avi")


def test_a_rollout_run_renders(run_dir, tmp_path, capsys):
    """A rollout run (no world.xml) is posed on the kinematic model, not refused for its fidelity."""
    out = tmp_path / "r.mp4"
    assert main(["video", str(run_dir), "--out", str(out), "--width", "160", "--height", "120",
                 "--quiet", "--no-shadows"]) == 0  # fmt: skip
    assert "5 frames" in capsys.readouterr().out and out.stat().st_size > 0


def test_an_interrupted_render_leaves_the_old_video(run_dir, tmp_path, monkeypatch, capsys):
    """Ctrl-C in the middle of a video: the old file stays as it was and no other is left."""
    from mjlos.viz import video

    real, calls = video.FrameRenderer.render, []

    def render(self, *a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(self, *a, **k)

    monkeypatch.setattr(video.FrameRenderer, "render", render)
    out = tmp_path / "v.mp4"
    out.write_bytes(b"the previous one")
    argv = [
        "video",
        str(run_dir),
        "--out",
        str(out),
        "--width",
        "160",
        "--height",
        "120",
        "--quiet",
    ]
    assert main(argv) == 130
    assert out.read_bytes() == b"the previous one"
    assert sorted(os.listdir(tmp_path)) == ["run", "v.mp4"]
