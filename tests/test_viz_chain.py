"""A relay chain's viz (issue 19): its recording read back link by link, each link's colour
against the exact test, a live recording equal to the replay, the links' colours in a frame at
their projected pixels, and ``mjlos run --relays K`` with ``--save`` and ``--video``."""

from __future__ import annotations

import json

import imageio.v2 as iio
import mujoco
import numpy as np
import pytest
import rerun as rr

from mjlos.core.chain import ChainConfig
from mjlos.core.missions import get_mission, needs
from mjlos.core.visibility import link_clear
from mjlos.experiments.relays import run_chain
from mjlos.experiments.runfolder import RunDir
from mjlos.sim import mjcf, overlay
from mjlos.tools import run as run_tool
from mjlos.viz import chain as viz_chain
from mjlos.viz import demo, rerun_log, video
from mjlos.viz.rerun_log import RunLogger
from tests.helpers import project

MISSION = get_mission(needs("canyon").mission)
CLEAR = int.from_bytes(bytes(rerun_log.CLEAR), "big")
BLOCKED = int.from_bytes(bytes(rerun_log.BLOCKED), "big")


def rows(path, entity: str, column: str) -> tuple[np.ndarray, list]:
    """``(steps, values)`` of one component of an entity's per-step chunks, sorted by step."""
    steps, values = [], []
    for c in rr.chunk.RrdReader(path).stream():
        if c.entity_path == entity and not c.is_static:
            b = c.to_record_batch()
            if column in b.schema.names:
                steps += b.column("step").to_pylist()
                values += b.column(column).to_pylist()
    order = np.argsort(steps, kind="stable")
    return np.array(steps)[order], [values[i] for i in order]


def exact_truth(world, nodes: np.ndarray) -> np.ndarray:
    """``(T, N)``: each link of ``nodes (T, N + 1, 3)`` clear by the compiled exact test."""
    tab = world.obstacles.table()
    return np.array([[link_clear(n[j + 1], n[j], tab) for j in range(len(n) - 1)] for n in nodes])


def recorded_nodes(path, relays: int) -> np.ndarray:
    """``(T, K + 2, 3)``: the rover, the relays and the scout where the recording put them."""
    paths = ["/world/ugv", *(f"/world/relay_{i}" for i in range(relays)), "/world/uav"]
    cols = [rows(path, p, "Transform3D:translation")[1] for p in paths]
    return np.array([[v[0] for v in col] for col in cols]).transpose(1, 0, 2)


def link_colors(path, j: int) -> tuple[np.ndarray, np.ndarray]:
    steps, colors = rows(path, f"/world/link_{j}", "LineStrips3D:colors")
    return steps, np.array([c[0] for c in colors])


def test_mjlos_run_relays_save_reads_back_link_by_link(tmp_path, capsys):
    """``mjlos run --preset canyon --relays 1 --save``: every link and UAV has its entity, every
    link its Φ̄, σ_blk and verdict series, one row per step; each link is coloured clear or
    blocked as the exact test says for the positions the recording shows."""
    out = tmp_path / "chain.rrd"
    argv = ["--preset", "canyon", "--relays", "1", "--fidelity", "kinematic",
            "--max-steps", "300", "--save", str(out), "--json"]  # fmt: skip
    assert run_tool.main(argv) == 0
    m = json.loads(capsys.readouterr().out)
    T = m["steps"] + 1
    assert m["relays"] == 1 and T == 301
    entities = rerun_log.entity_paths(out)
    want = {"/world/link_0", "/world/link_1", "/world/relay_0", "/world/relay_0/hull",
            "/world/uav", "/world/ugv", "/world/trails/relay_0", "/world/trails/uav",
            "/world/velocity/relay_0/modulated"}  # fmt: skip
    assert want <= entities, sorted(want - entities)
    assert "/world/los" not in entities and "/plots/los/phi_bar" not in entities
    series = rerun_log.read_series(out)
    for j in (0, 1):
        for kind in ("phi_bar", "sigma_blk", "clear"):
            steps, values = series[f"/plots/{kind}/link_{j}"]
            np.testing.assert_array_equal(steps, np.arange(T))
            assert values.shape == (T, 1) and np.all(np.isfinite(values))
    for who in ("relay_0", "uav", "ugv"):
        assert len(series[f"/plots/speed/{who}"][0]) == T
        assert series[f"/plots/eigenvalues/{who}"][1].shape == (T, 3)
    truth = exact_truth(MISSION.world("canyon", 0), recorded_nodes(out, 1))
    assert truth.shape == (T, 2)
    for j in (0, 1):
        steps, colors = link_colors(out, j)
        np.testing.assert_array_equal(steps, np.arange(T))
        np.testing.assert_array_equal(colors, np.where(truth[:, j], CLEAR, BLOCKED))
        np.testing.assert_array_equal(series[f"/plots/clear/link_{j}"][1][:, 0], truth[:, j])
    props = next(
        c for c in rr.chunk.RrdReader(out).stream() if c.entity_path == "/__properties/mjlos"
    )
    p = props.to_record_batch().to_pylist()[0]
    assert p["method"] == ["chain K=1"] and p["preset"] == ["canyon"]


def test_blocked_link_drawn_blocked_and_live_equals_replay(tmp_path):
    """The midpoint relay (the baseline) loses its links in the canyon: each link's colour follows
    the exact test at every step, blocked ones included; a recording logged live step by step
    (``RunLogger(relays=1).on_step``) holds the same series as the replay of the finished
    episode, and those are the trajectory's per-link diagnostics."""
    world = MISSION.world("canyon", 0)
    chain = ChainConfig(relays=1, placement="midpoint")
    live = tmp_path / "live.rrd"
    rec = rr.RecordingStream("mjlos_test", recording_id="live")
    rec.save(live)
    with RunLogger(rec, flush_every=7, relays=1) as logger:
        logger.log_world(world)
        ep = run_chain(world, 1, "rollout", MISSION.config(preset="canyon"), chain,
                       max_steps=300, on_step=logger.on_step(0.1))  # fmt: skip
    rec.flush()
    rec.disconnect()
    replay = rerun_log.save_recording(viz_chain.chain_run(ep, world, chain), tmp_path / "r.rrd")
    tr = ep.trajectory
    nodes = np.concatenate([tr.x_v[:, None], tr.x_u], axis=1)
    truth = exact_truth(world, nodes)
    assert not truth[:, 1].all() and truth[:, 1].any(), "link 1 must be blocked at some steps"
    for path in (live, replay):
        for j in (0, 1):
            steps, colors = link_colors(path, j)
            np.testing.assert_array_equal(steps, np.arange(len(tr.t)))
            np.testing.assert_array_equal(colors, np.where(truth[:, j], CLEAR, BLOCKED))
    s_live, s_replay = rerun_log.read_series(live), rerun_log.read_series(replay)
    assert set(s_live) == set(s_replay) == {"/" + p for p in rerun_log.chain_series(1)}
    for entity in s_live:
        np.testing.assert_array_equal(s_live[entity][0], s_replay[entity][0])
        np.testing.assert_array_equal(s_live[entity][1], s_replay[entity][1])
    for j in (0, 1):
        np.testing.assert_array_equal(
            s_replay[f"/plots/phi_bar/link_{j}"][1][:, 0], tr.diagnostics["phi_bar"][:, j]
        )
    np.testing.assert_array_equal(
        s_replay["/plots/eigenvalues/relay_0"][1], tr.diagnostics["eig_u"][:, 0]
    )


def colour_counts(frame: np.ndarray, px: np.ndarray) -> tuple[int, int]:
    """How many of the pixels ``px`` have a green / red 3×3 neighbourhood."""
    H, W = frame.shape[:2]
    inside = (px[:, 0] >= 2) & (px[:, 0] < W - 2) & (px[:, 1] >= 2) & (px[:, 1] < H - 2)
    green = red = 0
    for c, r in np.round(px[inside]).astype(int):
        rgb = frame[r - 1 : r + 2, c - 1 : c + 2].reshape(-1, 3).astype(int)
        green += np.max(rgb[:, 1] - np.maximum(rgb[:, 0], rgb[:, 2])) > 60
        red += np.max(rgb[:, 0] - np.maximum(rgb[:, 1], rgb[:, 2])) > 60
    return green, red


@pytest.fixture(scope="module")
def scripted_chain(tmp_path_factory) -> RunDir:
    """One relay over the parked rover of the blocking scene (link 0 along x = 5 m, clear); the
    scout flies from (25, 25, 15) to (25, 5, 15): link 1 clear at first, then through the tower."""
    world = demo.blocking_world()
    T = 41
    y = np.linspace(25.0, 5.0, T)
    x_u = np.zeros((T, 2, 3))
    x_u[:, 0] = (5.0, 25.0, 15.0)
    x_u[:, 1] = np.column_stack([np.full(T, 25.0), y, np.full(T, 15.0)])
    x_v = np.tile([5.0, 5.0, 0.0], (T, 1))
    arrays = {"t": 0.1 * np.arange(T), "x_u": x_u, "x_v": x_v,
              "los_exact_links": viz_chain.exact_links(x_u, x_v, world.obstacles)}  # fmt: skip
    xml = mjcf.to_xml(world, "kinematic", x_u[0, :-1])
    return RunDir(tmp_path_factory.mktemp("chain"), world, arrays, {"fidelity": "kinematic"}, xml)


def test_chain_frame_links_in_their_colours(scripted_chain):
    """Each link's pixels, found by projecting it through the MuJoCo camera (the model's
    overview, which sees the whole scene), are green where the exact test says it is clear and
    red where blocked; the relay is posed where the trajectory has it."""
    W, H, camera = 480, 360, "overview"
    cfg = video.VideoConfig(camera=camera, width=W, height=H, shadows=False, overlay=False,
                            trails=False, line_px=6.0, marker_px=0.0, legend=False)  # fmt: skip
    run = scripted_chain
    steps = [0, 40]
    frames = list(video.run_frames(run, cfg, steps=steps))
    posed = list(video.posed_steps(run, steps=steps))
    nodes = viz_chain.chain_nodes(run.arrays)
    truth = exact_truth(run.world, nodes)
    assert truth[0].all() and truth[40, 0] and not truth[40, 1], "the scene must block link 1"
    s = np.linspace(0.1, 0.9, 33)[:, None]
    for (k, model, data), frame in zip(posed, frames):
        ids = video.VehicleIds(model)
        np.testing.assert_allclose(data.site_xpos[ids.relay_sites[0]], run.arrays["x_u"][k, 0])
        for j in (0, 1):
            a, b = nodes[k, j + 1], nodes[k, j]
            green, red = colour_counts(frame, project(model, data, camera, a + s * (b - a), W, H))
            clear = bool(truth[k, j])
            assert (green, red)[not clear] >= 5, f"step {k} link {j}: green {green}, red {red}"
            assert (green, red)[clear] == 0, f"step {k} link {j}: the wrong colour on it"


def test_chain_frame_marks_every_uav(scripted_chain):
    """With markers on, the relay's violet and the scout's blue show at their own pixels (the
    overview camera at the last step, where the tower hides neither)."""
    W, H = 480, 360
    cfg = video.VideoConfig(camera="overview", width=W, height=H, shadows=False, overlay=False,
                            trails=False, line_px=0.0, marker_px=14.0, legend=False)  # fmt: skip
    run = scripted_chain
    frame = video.frame_at(run, -1, cfg)
    _, model, data = next(video.posed_steps(run, steps=[40]))
    for x, rgba in zip(run.arrays["x_u"][40], (video.RELAY_RGBA, video.UAV_RGBA)):
        c, r = np.round(project(model, data, "overview", x[None], W, H)[0]).astype(int)
        patch = frame[r - 2 : r + 3, c - 2 : c + 3].reshape(-1, 3).astype(float) / 255
        # the marker's hue: its channels in its colour's order (violet g < r < b, blue r < g < b)
        want = np.argsort(rgba[:3])
        hit = [np.array_equal(np.argsort(p), want) and p.max() - p.min() > 0.25 for p in patch]
        assert sum(hit) >= 5, f"no marker of colour {rgba[:3]} at {x}: {patch[::6]}"


def test_mjlos_run_relays_video(tmp_path, capsys):
    """``mjlos run --relays 1 --video FILE.mp4``: one frame per ``--video-stride`` steps of the
    chain's episode, at the size asked, not blank, changing, and with the clear links' green in
    every frame (the follow camera looks along the chain)."""
    out = tmp_path / "chain.mp4"
    argv = ["--preset", "canyon", "--relays", "1", "--fidelity", "rollout", "--max-steps", "60",
            "--video", str(out), "--video-size", "320x240", "--video-stride", "10", "--json"]  # fmt: skip
    assert run_tool.main(argv) == 0
    rows_ = json.loads(capsys.readouterr().out)["steps"] + 1
    with iio.get_reader(str(out)) as r:
        frames = np.array([f for f in r])
    assert frames.shape == (len(video.frame_steps(rows_, 10)), 240, 320, 3)
    assert all(f.std() > 10 for f in frames)
    assert np.abs(frames[-1].astype(int) - frames[0]).mean() > 0.5
    rgb = frames.astype(int)
    green = (rgb[..., 1] - np.maximum(rgb[..., 0], rgb[..., 2]) > 80).sum(axis=(1, 2))
    assert green.min() >= 20, f"a frame without a clear link's green: {green}"


def test_chain_flags_refused_where_they_still_do_not_work(tmp_path):
    base = ["--preset", "canyon", "--relays", "1"]
    with pytest.raises(ValueError, match="--video: one episode only"):
        run_tool.parse([*base, "--seeds", "0-1", "--video", str(tmp_path / "x.mp4")])
    with pytest.raises(ValueError, match="Rerun: one episode only"):
        run_tool.parse([*base, "--seeds", "0-1", "--save", str(tmp_path / "x.rrd")])
    with pytest.raises(ValueError, match="--out: not available with --relays 1"):
        run_tool.parse([*base, "--out", str(tmp_path / "run")])
    for method in ("chain", "chain_midpoint"):  # a chain's rows are not a single link's run
        with pytest.raises(ValueError, match=f"--method {method}: a relay chain's method"):
            run_tool.parse(["--method", method, "--max-steps", "3"])
    args = run_tool.parse([*base, "--video", str(tmp_path / "x.mp4")])
    assert args.video_config is not None
    assert run_tool.parse([*base, "--save", str(tmp_path / "x.rrd")]).save


def test_chain_logger_checks_its_columns():
    with pytest.raises(ValueError, match=r"relays: expected an integer in \[0, 4\]"):
        RunLogger(relays=5)
    logger = RunLogger(rr.RecordingStream("t"), relays=2)
    with pytest.raises(ValueError, match="unknown column"):
        logger.log_step(0, 0.0, x_u=np.zeros((3, 3)), x_v=np.zeros(3), los_ray_link=np.ones(3))
    with pytest.raises(ValueError, match="'x_u' has 2 UAVs, expected 3"):
        logger.log_trajectory(None, {"t": np.zeros(4), "x_u": np.zeros((4, 2, 3)),
                                     "x_v": np.zeros((4, 3))})  # fmt: skip
    with pytest.raises(ValueError, match=r"'phi_bar' has shape \(4, 2\), expected \(Tx3\)"):
        logger.log_trajectory(None, {"t": np.zeros(4), "x_u": np.zeros((4, 3, 3)),
                                     "x_v": np.zeros((4, 3)), "phi_bar": np.zeros((4, 2))})  # fmt: skip


def test_draw_links_into_a_scene():
    """Each link of a chain is a tube of capsules from node j + 1 to node j in its own colour."""
    world = demo.blocking_world()
    model = mujoco.MjModel.from_xml_string(mjcf.to_xml(world))
    scene = mujoco.MjvScene(model, maxgeom=40)
    nodes = np.array([[0.0, 0.0, 0.0], [0.0, 10.0, 10.0], [10.0, 10.0, 10.0]])
    video.draw_links(scene, nodes, np.array([True, False]), radius_m=0.2, pieces=4)
    assert scene.ngeom == 8
    for j, rgba in ((0, video.CLEAR_RGBA), (1, video.BLOCKED_RGBA)):
        geoms = [scene.geoms[i] for i in range(4 * j, 4 * j + 4)]
        a, b = nodes[j + 1], nodes[j]
        for i, g in enumerate(geoms):
            np.testing.assert_allclose(g.rgba, rgba)
            axis = g.mat.reshape(3, 3)[:, 2] * g.size[2]
            np.testing.assert_allclose(g.pos - axis, a + i / 4 * (b - a), atol=1e-4)
    video.draw_links(scene, nodes, None, pieces=4)  # unknown: grey
    np.testing.assert_allclose(scene.geoms[scene.ngeom - 1].rgba, overlay.UNKNOWN_RGBA)
    with pytest.raises(ValueError, match="expected 2 verdicts"):
        video.draw_links(scene, nodes, [True])


def test_live_recorder_draws_a_chain_physics(tmp_path):
    """``VideoRecorder.add_frame`` on a :class:`ChainPhysics` finds the relays itself and takes
    each link's ray verdict: one frame per step, each with the relay's violet marker."""
    from mjlos.sim.physics import ChainPhysics

    world = demo.blocking_world()
    starts = np.array([[5.0, 25.0, 15.0], world.start_u])
    physics = ChainPhysics.from_chain(world, starts, "kinematic")
    physics.reset_to_start()
    cfg = video.VideoConfig(camera="overview", width=320, height=240)
    with video.VideoRecorder(tmp_path / "live.mp4", cfg) as rec:
        for _ in range(6):
            rec.add_frame(physics, physics.link_rays(), phi_bar=np.array([0.9, 0.4]))
            physics.set_commands(np.array([[0.0, 0.0, 0.0], [0.0, -5.0, 0.0]]), np.zeros(3))
            physics.step(10)
    assert rec.frames == 6
    with iio.get_reader(str(tmp_path / "live.mp4")) as r:
        frames = np.array([f for f in r]).astype(int)
    assert frames.shape == (6, 240, 320, 3) and frames.std() > 10
    r, g, b = frames[..., 0], frames[..., 1], frames[..., 2]
    violet = ((b - g > 80) & (r - g > 40)).sum(axis=(1, 2))
    assert violet.min() >= 10, f"a frame without the relay's marker: {violet}"
