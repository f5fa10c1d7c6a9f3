"""Rerun recordings: a replayed run and a live stream read back through Rerun's own reader."""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from mjlos.core.world import sample_world
from mjlos.tools import replay
from mjlos.tools import run as run_tool
from mjlos.viz import demo, rerun_log
from mjlos.viz.rerun_log import RunLogger
from tests.helpers import default_sigint

ENTITIES = {
    "/world/obstacles", "/world/ground", "/world/uav", "/world/ugv", "/world/uav/hull",
    "/world/ugv/chassis", "/world/trails/uav", "/world/trails/ugv", "/world/los",
    "/world/velocity/uav/nominal", "/world/velocity/uav/modulated", "/world/velocity/ugv/modulated",
    "/world/modulation/uav", "/world/goals/uav", "/world/goals/ugv", "/world/starts/uav",
    "/plots/los/phi_bar", "/plots/raw/phi_los", "/plots/los/sigma_blk", "/plots/eigenvalues/uav",
    "/plots/eigenvalues/ugv", "/plots/speed/uav", "/plots/speed/ugv", "/plots/clearance/uav",
    "/plots/clearance/ugv", "/plots/clearance/lead", "/plots/distance/e_d", "/plots/raw/lyapunov",
    "/plots/los/ray",
}  # fmt: skip


def read_rrd(path: Path, streamed: bool = False) -> dict[str, list]:
    """Every chunk of an .rrd as ``{entity: [chunks]}``, by ``rerun.chunk.RrdReader``.

    A file the SDK wrote must be complete (a missing footer fails); one that ``rerun --save``
    streamed never has a footer (it writes as it receives, until killed).
    """
    out: dict[str, list] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        if streamed:
            warnings.filterwarnings("ignore", message="RRD file has no footer")
        for chunk in rr.chunk.RrdReader(path).stream():
            out.setdefault(chunk.entity_path, []).append(chunk)
    return out


def scalar_column(chunks, timeline: str = "step") -> tuple[np.ndarray, np.ndarray]:
    steps, values = [], []
    for c in chunks:
        if c.is_static:
            continue
        b = c.to_record_batch()
        steps.append(b.column(timeline).to_numpy())
        values.extend(b.column("Scalars:scalars").to_pylist())
    s = np.concatenate(steps)
    order = np.argsort(s, kind="stable")
    return s[order], np.array(values, dtype=float)[order]


@pytest.fixture(scope="module")
def world():
    return sample_world("dense", 0)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, world):
    a = demo.straight_run(world, steps=120)
    return demo.write_run(
        tmp_path_factory.mktemp("run"), world, a, {"method": "straight", "fidelity": "kinematic"}
    )


def check_recording(path: Path, arrays: dict, streamed: bool = False) -> dict:
    data = read_rrd(path, streamed)
    missing = ENTITIES - set(data)
    assert not missing, f"entities missing from {path.name}: {sorted(missing)}"
    T = len(arrays["t"])
    for entity, col in (
        ("/plots/eigenvalues/uav", "eig_u"),
        ("/plots/eigenvalues/ugv", "eig_v"),
        ("/plots/los/phi_bar", "phi_bar"),
    ):
        steps, values = scalar_column(data[entity])
        np.testing.assert_array_equal(steps, np.arange(T))
        np.testing.assert_array_equal(values, np.asarray(arrays[col], dtype=float).reshape(T, -1))
    # the sim_time timeline holds t (a duration, in ns)
    b = next(c for c in data["/plots/los/phi_bar"] if not c.is_static).to_record_batch()
    assert b.schema.field("sim_time").type.unit == "ns"
    ns = np.asarray(b.column("sim_time").cast("int64"))
    steps = b.column("step").to_numpy()
    np.testing.assert_allclose(ns * 1e-9, arrays["t"][steps], atol=1e-9)
    return data


def test_replay_into_rrd_reads_back_step_for_step(run_dir, tmp_path):
    out = tmp_path / "replay.rrd"
    assert replay.main([str(run_dir), "--save", str(out)]) == 0
    with np.load(run_dir / "trajectory.npz") as z:
        arrays = {k: z[k] for k in z.files}
    data = check_recording(out, arrays)
    # the LOS segment per step, coloured by the ray verdict
    rows = []
    for c in data["/world/los"]:
        if not c.is_static:
            b = c.to_record_batch()
            rows += list(
                zip(b.column("step").to_pylist(), b.column("LineStrips3D:colors").to_pylist())
            )
    rows.sort()
    clear_rgba = int.from_bytes(bytes(rerun_log.CLEAR), "big")
    blocked_rgba = int.from_bytes(bytes(rerun_log.BLOCKED), "big")
    colors = np.array([r[1][0] for r in rows])
    np.testing.assert_array_equal(colors, np.where(arrays["los_ray"], clear_rgba, blocked_rgba))
    assert (~arrays["los_ray"]).any() and arrays["los_ray"].any()
    # recording properties from metrics.json
    props = data["/__properties/mjlos"][0].to_record_batch().to_pylist()[0]
    assert props["method"] == ["straight"] and props["preset"] == ["dense"] and props["seed"] == [0]


def test_read_series_matches_the_reader(run_dir, tmp_path):
    out = tmp_path / "replay.rrd"
    replay.main([str(run_dir), "--save", str(out)])
    series = rerun_log.read_series(out)
    steps, values = series["/plots/eigenvalues/uav"]
    np.testing.assert_array_equal(steps, np.arange(len(values)))
    with np.load(run_dir / "trajectory.npz") as z:
        np.testing.assert_array_equal(values, z["eig_u"])
    assert set(series) >= {e for e in ENTITIES if e.startswith("/plots/")}


def test_live_log_step_equals_log_trajectory(world, tmp_path):
    """Step-by-step logging (buffered, odd batch size) records exactly what the replay records."""
    a = demo.straight_run(world, steps=60)
    live, whole = tmp_path / "live.rrd", tmp_path / "whole.rrd"
    rec = rr.RecordingStream("mjlos_test", recording_id="live")
    rec.save(live)
    with RunLogger(rec, flush_every=7) as logger:
        logger.log_world(world)
        for k in range(len(a["t"])):
            logger.log_step(k, a["t"][k], **{n: v[k] for n, v in a.items() if n != "t"})
    rec.flush()
    rec.disconnect()
    rec = rr.RecordingStream("mjlos_test", recording_id="whole")
    rec.save(whole)
    RunLogger(rec).log_trajectory(world, a)
    rec.flush()
    rec.disconnect()
    s_live, s_whole = rerun_log.read_series(live), rerun_log.read_series(whole)
    assert set(s_live) == set(s_whole)
    for entity in s_live:
        np.testing.assert_array_equal(s_live[entity][0], s_whole[entity][0])
        np.testing.assert_array_equal(s_live[entity][1], s_whole[entity][1])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rerun_binary() -> Path:
    import rerun_cli

    exe = Path(rerun_cli.__file__).parent / "rerun"
    if not exe.is_file():
        pytest.skip(f"no bundled rerun binary at {exe}")
    return exe


def test_live_stream_to_a_headless_rerun(world, tmp_path):
    """``rerun --port P --save OUT.rrd`` without a display receives what ``mjlos run --connect
    URL`` streams over gRPC, step for step."""
    port, out = _free_port(), tmp_path / "live.rrd"
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    log_file = (tmp_path / "rerun.log").open("wb")
    proc = subprocess.Popen(
        [str(_rerun_binary()), "--port", str(port), "--save", str(out)],
        env=env, stdout=log_file, stderr=subprocess.STDOUT, start_new_session=True,
        preexec_fn=default_sigint,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
                break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    log = (tmp_path / "rerun.log").read_text(errors="replace")
                    pytest.fail(f"rerun did not listen on port {port}: {log[-2000:]}")
                time.sleep(0.1)
        run_dir = tmp_path / "run"
        argv = ["--fidelity", "rollout", "--max-steps", "50", "--out", str(run_dir),
                "--connect", f"rerun+http://127.0.0.1:{port}/proxy"]  # fmt: skip
        assert run_tool.main(argv) == 0  # mjlos run streams every step as it goes
        with np.load(run_dir / "trajectory.npz") as z:
            a = {k: z[k] for k in z.files}
        deadline = time.monotonic() + 20
        while True:  # rerun writes as it receives: wait until the last step is in the file
            if out.is_file():
                with warnings.catch_warnings():
                    warnings.filterwarnings("ignore", message="RRD file has no footer")
                    s = rerun_log.read_series(out)
                if len(s.get("/plots/los/phi_bar", ((),))[0]) == len(a["t"]):
                    break
            if time.monotonic() > deadline:
                pytest.fail("the live stream did not reach the .rrd file")
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
        log_file.close()
    check_recording(out, a, streamed=True)


def test_mjlos_run_save_writes_the_run_it_saved(tmp_path):
    """``mjlos run --save OUT.rrd``: the recording (written after the run) holds the run's own
    columns step for step."""
    out, run_dir = tmp_path / "run.rrd", tmp_path / "run"
    assert run_tool.main(["--fidelity", "rollout", "--max-steps", "40", "--out", str(run_dir),
                          "--save", str(out)]) == 0  # fmt: skip
    with np.load(run_dir / "trajectory.npz") as z:
        a = {k: z[k] for k in z.files}
    s = rerun_log.read_series(out)
    np.testing.assert_array_equal(s["/plots/los/phi_bar"][1][:, 0], a["phi_bar"])
    np.testing.assert_array_equal(s["/plots/eigenvalues/uav"][1], a["eig_u"])
    assert len(s["/plots/los/phi_bar"][0]) == 41


def test_rerun_flags_are_opt_in(tmp_path):
    p = argparse.ArgumentParser()
    rerun_log.add_rerun_args(p)
    assert rerun_log.rerun_setup(p.parse_args([])) is None
    assert rerun_log.rerun_setup(p.parse_args(["--headless"])) is None
    args = p.parse_args(["--save", str(tmp_path / "x.rrd")])
    assert rerun_log.rerun_wanted(args)
    for flags in (
        ["--spawn"],
        ["--connect"],
        ["--url", "rerun+http://127.0.0.1:1/proxy"],
        ["--serve"],
    ):
        assert rerun_log.rerun_wanted(p.parse_args(flags))
    rec = rerun_log.rerun_setup(args)
    RunLogger(rec).log_trajectory(
        sample_world("sparse", 1), demo.straight_run(sample_world("sparse", 1), 5)
    )
    rerun_log.rerun_teardown(args, rec)
    assert "/world/los" in rerun_log.entity_paths(tmp_path / "x.rrd")


def test_ellipsoid_axes_are_the_basis_columns():
    """The ellipsoid's quaternion rotates the x, y, z axes onto the columns of basis_u."""
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(20, 3, 3)))
    q[:, :, 2] *= np.sign(np.linalg.det(q))[:, None]  # proper rotations
    xyzw = rerun_log._quat_from_matrix(q)
    for r, (x, y, z, w) in zip(q, xyzw):
        rot = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])  # fmt: skip
        np.testing.assert_allclose(rot, r, atol=1e-12)


def test_replay_poses_from_qpos(world, tmp_path):
    """With qpos recorded, the vehicles' transforms carry the MuJoCo body attitudes."""
    import mujoco

    a, xml = demo.simulate(world, "dynamic", 15, policy=demo.PursuitPolicy(world, speed_u=4.0))
    run = demo.write_run(tmp_path / "dyn", world, a, {"fidelity": "dynamic"}, xml)
    out = tmp_path / "dyn.rrd"
    assert replay.main([str(run), "--save", str(out)]) == 0
    b = [c.to_record_batch() for c in read_rrd(out)["/world/uav"] if not c.is_static]
    quats = np.array(
        [q[0] for batch in b for q in batch.column("Transform3D:quaternion").to_pylist()]
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    body = model.body("uav/base").id
    want = []
    for q in a["qpos"]:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        want.append(data.xquat[body][[1, 2, 3, 0]])
    np.testing.assert_allclose(quats, np.array(want), atol=1e-6)
    assert np.degrees(2 * np.arccos(np.clip(np.abs(quats[:, 3]), 0, 1))).max() > 2.0  # it tilts


def test_bad_input_names_the_problem(tmp_path, world):
    with pytest.raises(ValueError, match="does not exist"):
        replay.main([str(tmp_path / "nowhere"), "--save", str(tmp_path / "x.rrd")])
    run = demo.write_run(tmp_path / "r", world, demo.straight_run(world, 5))
    with np.load(run / "trajectory.npz") as z:
        arrays = {k: z[k] for k in z.files if k != "x_u"}
    np.savez(run / "trajectory.npz", **arrays)
    with pytest.raises(ValueError, match="'x_u'"):
        replay.main([str(run), "--save", str(tmp_path / "x.rrd")])
    with pytest.raises(ValueError, match="no Rerun sink"):
        replay.main([str(run)])
    logger = RunLogger(rr.RecordingStream("t"))
    with pytest.raises(ValueError, match="unknown column"):
        logger.log_step(0, 0.0, x_u=np.zeros(3), x_v=np.zeros(3), phibar=0.2)
    with pytest.raises(ValueError, match="'eig_u' has shape"):
        logger.log_trajectory(None, {"t": np.zeros(3), "x_u": np.zeros((3, 3)), "x_v": np.zeros((3, 3)),
                                     "eig_u": np.zeros((3, 2))})  # fmt: skip
