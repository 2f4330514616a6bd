"""``fps-plot move``: a field's robot move of a log drawn as a frame strip and a GIF.

The log is made here: a real whole-wok plan (a seeded design, fps_coords.paths.plan_paths with the
APO collision model), its trajectory and /fps/robot/moves record (MoveLogic.records), joint
states of the unfold (planned + a per-robot offset, as a blind move's error; one robot missing
from every state) and the fold (time-reversed) without joint states."""

import os
import sys

import numpy as np
import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("rclpy")

from rclpy.serialization import serialize_message  # noqa: E402

from fps_coords import Instrument  # noqa: E402
from fps_coords.plot.cli import main as plot_main  # noqa: E402
from fps_coords.plot.move import (JointStateDecoder, draw_move, gif_times, read_moves,  # noqa: E402
                                  write_gif)
from fps_coords.plot.scene import robot_geometry  # noqa: E402
from fps_coords.plot.wok import find_artist  # noqa: E402
from fps_msgs_py.joints import angles_to_joint_state, joint_state_to_angles, path_to_joint_trajectory  # noqa: E402
from fps_msgs_py.topics import JOINT_STATES, ROBOT_MOVES, ROBOT_TRAJECTORY, TOPICS  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
T0 = 1_797_219_000_000_000_000
FIELD, DESIGN = 7, 70
STEP_S = 0.5  # joint states every 0.5 s (the simulator: 0.1 s) keep the log small


def _writer(path, topics):
    from fps_coords.log.msgdef import ros_type_name
    from fps_coords.log.qos import qos_to_dict
    from fps_coords.log.recorder import recording_metadata
    from fps_coords.log.writer import LogWriter

    w = LogWriter(str(path), {"recording": recording_metadata("APO", "plan.yaml", "config/apo", start_ns=T0)})
    for t in topics:
        w.add_topic(t.name, ros_type_name(t.msg_type), qos_to_dict(t.qos))
    return w


@pytest.fixture(scope="module")
def inst():
    return Instrument("APO")


@pytest.fixture(scope="module")
def move_log(tmp_path_factory, inst):
    from fps_coords.collision import CollisionModel
    from fps_coords.nodes.logic import MoveLogic
    from fps_coords.paths import plan_paths

    sys.path.insert(0, os.path.join(ROOT, "bench"))
    try:
        from bench_paths import design_targets
    finally:
        sys.path.remove(os.path.join(ROOT, "bench"))
    model = CollisionModel("APO")
    ta, tb, assigned = design_targets(inst, np.random.default_rng(5))
    plan = plan_paths(model, ta, tb, assigned=assigned)
    assert plan.clean
    fold = plan.reversed()
    logic = MoveLogic(model)
    ids = np.asarray(model.robots.positioner_id, np.int64)
    n = len(ids)
    rng = np.random.default_rng(9)
    offset_a, offset_b = rng.uniform(-0.05, 0.05, n), rng.uniform(-0.05, 0.05, n)
    moving = np.nonzero((np.ptp(plan.alpha, 0) > 1.0) & (plan.status == 0))[0]
    missing = int(moving[0])  # a moving robot absent from every joint state: drawn as planned
    keep = np.arange(n) != missing
    path = tmp_path_factory.mktemp("move") / "move.mcap"
    w = _writer(path, [TOPICS[ROBOT_TRAJECTORY.name], ROBOT_MOVES, JOINT_STATES])
    s1 = T0
    s2 = T0 + int(round(plan.duration * 1e9)) + 60 * 10**9
    times = np.append(np.arange(0.0, plan.duration, STEP_S), plan.duration)
    actual = []
    for stamp, p in ((s1, plan), (s2, fold)):
        traj = path_to_joint_trajectory(ids, p.time, p.alpha, p.beta, stamp)
        w.write(ROBOT_TRAJECTORY.name, serialize_message(traj), log_time_ns=stamp)
        rec = ROBOT_MOVES.to_msg(logic.records(p, FIELD, DESIGN, s1), stamp)
        w.write(ROBOT_MOVES.name, serialize_message(rec), log_time_ns=stamp)
    for t in times:  # the unfold's actual angles, not the fold's
        a, b = plan.at(t)
        a, b = a + offset_a, b + offset_b
        stamp = s1 + int(round(t * 1e9))
        actual.append((stamp, a, b))
        js = angles_to_joint_state(ids[keep], a[keep], b[keep], stamp)
        w.write(JOINT_STATES.name, serialize_message(js), log_time_ns=stamp)
    w.close()
    return dict(path=str(path), plan=plan, fold=fold, ids=ids, missing=missing, actual=actual, s1=s1, s2=s2)


def _panel_titles(fig):
    return [ax.get_title() for ax in fig.axes]


def _beta_segments(ax):
    return np.asarray(find_artist(ax, "beta_arms").get_segments())


def _alpha_segments(ax):
    return np.asarray(find_artist(ax, "alpha_arms").get_segments())


def test_read_moves_pairs_trajectory_record_and_joint_states(move_log):
    plan, ids, miss = move_log["plan"], move_log["ids"], move_log["missing"]
    moves = read_moves(move_log["path"])
    assert [(m.field_id, m.design_id, m.unfold) for m in moves] == [(FIELD, DESIGN, True), (FIELD, DESIGN, False)]
    m, f = moves
    assert m.stamp_ns == move_log["s1"] and f.stamp_ns == move_log["s2"] and m.site == "APO"
    np.testing.assert_array_equal(m.positioner_id, ids)
    np.testing.assert_array_equal(m.status, plan.status)
    assert m.duration == plan.duration and m.min_clearance == plan.min_clearance
    np.testing.assert_allclose(m.alpha, plan.alpha, atol=1e-12)
    np.testing.assert_allclose(m.time_s, plan.time, atol=1e-9)
    t_ns, ja, jb = m.joint_states
    assert len(t_ns) == len(move_log["actual"]) and ja.shape == (len(t_ns), len(ids)) == jb.shape
    np.testing.assert_array_equal(t_ns, [s for s, _, _ in move_log["actual"]])
    assert np.isnan(ja[:, miss]).all() and np.isfinite(np.delete(ja, miss, 1)).all()
    np.testing.assert_allclose(np.delete(ja[-1], miss), np.delete(move_log["actual"][-1][1], miss), atol=1e-9)
    assert len(f.joint_states[0]) == 0  # none stamped in the fold's span
    only = read_moves(move_log["path"], field_id=FIELD, unfold=False)
    assert len(only) == 1 and not only[0].unfold
    assert read_moves(move_log["path"], field_id=FIELD + 1) == []
    assert m.counts()["reached"] == int((plan.status == 0).sum())


def test_frame_strip_panels_and_end_angles(move_log, inst):
    plan, ids, miss = move_log["plan"], move_log["ids"], move_log["missing"]
    m = read_moves(move_log["path"], field_id=FIELD, unfold=True)[0]
    fig = draw_move(m, inst, frames=8)
    assert len(fig.axes) == 8
    times = np.linspace(0, plan.duration, 8)
    assert _panel_titles(fig) == [f"t = {t:.2f} s (actual + planned)" for t in times]
    title = fig._suptitle.get_text()
    counts = m.counts()
    assert f"field {FIELD} design {DESIGN}" in title and f"{plan.duration:.2f} s" in title
    assert f"{counts['reached']} reached, {counts['deadlocked']} deadlocked" in title
    assert f"min clearance {plan.min_clearance:.3f} mm" in title
    # the last panel (t = duration): the actual end angles; the robot missing from the states planned
    end_a, end_b = move_log["actual"][-1][1].copy(), move_log["actual"][-1][2].copy()
    end_a[miss], end_b[miss] = plan.alpha[-1][miss], plan.beta[-1][miss]
    beta_seg, alpha_seg = _beta_segments(fig.axes[-1]), _alpha_segments(fig.axes[-1])
    assert beta_seg.shape == (len(ids), 2, 2)
    want = robot_geometry(inst, end_a, end_b, "boss", robots=ids)
    np.testing.assert_allclose(beta_seg[:, 1], want.fibre, atol=1e-9)
    np.testing.assert_allclose(alpha_seg[:, 1], want.beta_axis, atol=1e-9)
    # forward geometry of single robots, from the instrument's transforms
    for j in (miss, int(np.nonzero(np.ptp(plan.alpha, 0) > 1.0)[0][-1]), 0):
        x, y, _ = inst.convert(end_a[j], end_b[j], from_frame="positioner", to_frame="wok", robot=ids[j],
                               fiber="boss")
        np.testing.assert_allclose(beta_seg[j, 1], [float(np.squeeze(x)), float(np.squeeze(y))], atol=1e-9)
        ax_, ay_, _ = inst.convert(0.0, 0.0, from_frame="tangent", to_frame="wok", robot=ids[j])
        np.testing.assert_allclose(alpha_seg[j, 0], [float(np.squeeze(ax_)), float(np.squeeze(ay_))], atol=1e-9)
    # the actual angles, not the plan's: the offsets move the fibres by up to ~0.1 mm
    planned = robot_geometry(inst, plan.alpha[-1], plan.beta[-1], "boss", robots=ids).fibre
    d = np.hypot(*(beta_seg[:, 1] - planned).T)
    assert d[miss] < 1e-9 and np.median(np.delete(d, miss)) > 1e-3
    # the first panel: the states' start
    start = robot_geometry(inst, move_log["actual"][0][1], move_log["actual"][0][2], "boss", robots=ids).fibre
    np.testing.assert_allclose(np.delete(_beta_segments(fig.axes[0])[:, 1], miss, 0), np.delete(start, miss, 0),
                               atol=1e-9)
    from fps_coords.plot.wok import pyplot

    pyplot().close(fig)


def test_fold_without_joint_states_is_the_plan(move_log, inst):
    fold, ids = move_log["fold"], move_log["ids"]
    f = read_moves(move_log["path"], field_id=FIELD, unfold=False)[0]
    fig = draw_move(f, inst, frames=3)
    assert len(fig.axes) == 3
    assert _panel_titles(fig) == [f"t = {t:.2f} s (planned)" for t in np.linspace(0, fold.duration, 3)]
    assert "planned trajectory (no joint states" in fig._suptitle.get_text() and ": fold " in fig._suptitle.get_text()
    want = robot_geometry(inst, fold.alpha[-1], fold.beta[-1], "boss", robots=ids).fibre
    np.testing.assert_allclose(_beta_segments(fig.axes[-1])[:, 1], want, atol=1e-9)
    np.testing.assert_allclose(fold.alpha[-1], 10.0) and np.testing.assert_allclose(fold.beta[-1], 170.0)
    mid_a, mid_b = fold.at(fold.duration / 2)  # linear between the trajectory's points
    mid = robot_geometry(inst, mid_a, mid_b, "boss", robots=ids).fibre
    np.testing.assert_allclose(_beta_segments(fig.axes[1])[:, 1], mid, atol=1e-9)
    from fps_coords.plot.wok import pyplot

    pyplot().close(fig)


def test_cli_writes_png_and_gif(move_log, tmp_path, capsys):
    from PIL import Image

    png, gif = tmp_path / "move.png", tmp_path / "move.gif"
    assert plot_main(["move", "--log", move_log["path"], "--field", str(FIELD), "-o", str(png),
                      "--gif", str(gif)]) == 0
    assert capsys.readouterr().out.split() == [str(png), str(gif)]
    with Image.open(png) as im:
        assert im.size[0] > 1000 and im.size[1] > 500
    want = gif_times(move_log["plan"].duration)
    dur = move_log["plan"].duration
    assert len(want) == min(60, int(np.ceil(4 * dur)) + 1) and want[0] == 0 and want[-1] == dur  # 4 per s, cap 60
    with Image.open(gif) as im:
        assert im.n_frames == len(want)
    # a fold, 3 panels, SVG
    svg = tmp_path / "fold.svg"
    assert plot_main(["move", "--log", move_log["path"], "--field", str(FIELD), "--fold", "--frames", "3",
                      "-o", str(svg)]) == 0
    assert svg.read_text()[:200].lstrip().startswith("<?xml")


def test_gif_frame_count_short(move_log, inst, tmp_path):
    from PIL import Image

    m = read_moves(move_log["path"], field_id=FIELD, unfold=True, joint_states=False)[0]
    out = tmp_path / "few.gif"
    assert write_gif(m, out, inst, times=[0.0, 1.0, 2.0, m.duration]) == 4
    with Image.open(out) as im:
        assert im.n_frames == 4


def test_cli_errors_exit_2(move_log, tmp_path, capsys):
    path = move_log["path"]
    out = str(tmp_path / "x.png")
    assert plot_main(["move", "--log", path, "--field", str(FIELD + 1), "-o", out]) == 2
    err = capsys.readouterr().err
    assert f"field {FIELD + 1} has no unfold" in err and f"the log's moves: field {FIELD} unfold, fold" in err
    assert plot_main(["move", "--log", path, "--field", str(FIELD), "--gif", str(tmp_path / "x.avi")]) == 2
    assert ".gif" in capsys.readouterr().err
    from matplotlib import animation

    if not animation.writers.is_available("ffmpeg"):
        assert plot_main(["move", "--log", path, "--field", str(FIELD), "--gif", str(tmp_path / "x.mp4")]) == 2
        assert "needs ffmpeg" in capsys.readouterr().err
    # a log without trajectories
    bare = tmp_path / "states_only.mcap"
    w = _writer(bare, [JOINT_STATES])
    ids = move_log["ids"]
    w.write(JOINT_STATES.name, serialize_message(angles_to_joint_state(ids, np.full(len(ids), 10.0),
                                                                       np.full(len(ids), 170.0), T0)),
            log_time_ns=T0)
    w.close()
    assert plot_main(["move", "--log", str(bare), "--field", str(FIELD), "-o", out]) == 2
    err = capsys.readouterr().err
    assert "a move picture needs /fps/robot/trajectory" in err and "/fps/robot/joint_states (1)" in err
    assert not os.path.exists(out)


def test_joint_state_decoder_matches_the_library():
    rng = np.random.default_rng(2)
    ids = rng.permutation(np.arange(1, 40))
    dec = JointStateDecoder()
    for k in range(3):
        a, b = rng.uniform(0, 360, len(ids)), rng.uniform(0, 180, len(ids))
        msg = angles_to_joint_state(ids if k < 2 else ids[::-1], a if k < 2 else a[::-1], b if k < 2 else b[::-1], T0)
        if k == 1:  # joints in another order: re-parsed
            order = rng.permutation(len(msg.name))
            msg.name = [msg.name[i] for i in order]
            msg.position = type(msg.position)("d", np.asarray(msg.position)[order].tobytes())
        got, want = dec(msg), joint_state_to_angles(msg)
        for g, w_ in zip(got, want):
            np.testing.assert_array_equal(g, w_)
