"""The shipped short plan through the whole suite on sim time at max speed, recorded to MCAP:
completes, the guider loop converges (read from the recorded log), a rerun (composed in one
process) commands the same angles, and Ctrl-C shuts everything down cleanly."""

import os
import signal
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from nodes_helpers import ROOT, assert_night_exited_cleanly, node_log_lines  # noqa: E402

from fps_coords.log.audit import audit  # noqa: E402
from fps_coords.log.compare import compare_offline  # noqa: E402
from fps_coords.log.reader import LogReader  # noqa: E402
from fps_coords.sim.summary import CONVERGED_PPM  # noqa: E402
from launch_scripts.launch_suite import child_environment  # noqa: E402
from launch_scripts.night import run_night  # noqa: E402

SHORT = os.path.join(ROOT, "config", "plans", "short_apo.yaml")
MAX_ITERATIONS = 10  # documented: 300 ppm -> < 5 ppm within 10 guider iterations (min_points 3, 100 ppm/step)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = []
    for compose in (False, False, True):  # two runs as processes (reproducibility), one composed
        d = tmp_path_factory.mktemp("compose" if compose else "processes")
        lines = []
        out.append(run_night(SHORT, compose=compose, output=str(d / "night.mcap"), keep_commands=True,
                             log=lines.append))
        out[-1]["driver_lines"] = lines
    return out


def test_short_night_completes_and_is_recorded(runs):
    for res in runs:
        assert_night_exited_cleanly(res)
        assert "recorder" in res["codes"] and not res["interrupted"]
        s = res["summary"]
        assert s["observed"] == 2 and s["skipped"] == 0
        for f in s["fields"]:
            assert f["updates"] == 120 and f["targets"] == 500 and f["outside_max"] == 0, (f, res["driver_lines"])
            assert f["placed_min"] + f["unreachable_max"] + f["lost_max"] >= 490
        with LogReader(res["output"]) as r:
            counts = {t.name: t.count for t in r.topics()}
        # one command per update, nothing lost (contract v2: the scale is latched with history, so no
        # row is overwritten before the recorder has it): the start-up scale row + one per exposure.
        # 2 x 120 window updates, the warm-up and the slew update, and one update at each of the 6
        # robot moves' ends (the clock jumps over a 31-35 s move, or the 1 s FVC correction, and
        # crosses a boresight tick).
        assert counts["/fps/robot/commands"] == counts["/fps/field/wok_targets"] == counts["/fps/boresight"] == 248, (
            counts, node_log_lines(res, "recorder:"))
        assert counts["/fps/guider/scale"] == 249
        res_audit = audit(res["output"])
        assert res_audit.ok and res_audit.field_changes == 1, res_audit.lines()
        cmp = compare_offline(res["output"])
        assert cmp.ok and cmp.max_deg == 0.0 and cmp.n_commands == 248, cmp.lines()


def test_guider_converges_and_tracks_the_drift_from_the_log(runs):
    res = runs[0]
    s = res["summary"]  # computed from the MCAP (run_night reads it back), not from the simulator
    err, t = s["scale_error_ppm"], s["scale_error_t_ns"]
    truth = res["plan"].truth
    # The truth starts 300 ppm off. Before the window the guider has three exposures (the warm-up
    # update and the updates at the ends of the unfold and the FVC correction): with min_points 3
    # it takes its first 100 ppm step there, so the window's first iteration is ~200 ppm off.
    assert 190 < abs(err[0]) < 210
    assert s["converged_after"] is not None and s["converged_after"] <= MAX_ITERATIONS, err[:15]
    assert np.all(np.abs(err[s["converged_after"]:]) < CONVERGED_PPM)
    drift_ppm = (truth.scale(t[-1]) / truth.scale(t[s["converged_after"]]) - 1) * 1e6
    assert abs(drift_ppm) > CONVERGED_PPM  # the truth moved by more than the tolerance meanwhile
    assert s["fields"][1]["placement_um_max"] < CONVERGED_PPM * 1e-6 * 330 * 1e3  # < 1.7 um once converged


def test_rerun_commands_the_same_angles(runs):
    """Identical command streams, counts and values, in the three runs (two as processes, one
    composed): the joins are by identity and stamp, never by arrival order."""
    def why(k):  # which run, which stamps, and what the recorder said it received and dropped
        got = set(runs[k]["logged"].commands)
        return (f"run {k} ({'composed' if k == 2 else 'processes'}): {len(got)} command stamps; "
                f"missing vs run 0: {sorted(set(runs[0]['logged'].commands) - got)[:10]}; "
                f"recorder: {node_log_lines(runs[k], 'recorder:')}; driver: {runs[k]['driver_lines'][-3:]}")

    a = runs[0]["logged"].commands
    assert len(a) == 248, why(0)
    for k, other in enumerate(runs[1:], 1):
        b = other["logged"].commands
        assert sorted(a) == sorted(b), why(k)
        for t in a:
            assert np.array_equal(a[t][0], b[t][0])
            assert np.array_equal(a[t][1], b[t][1]) and np.array_equal(a[t][2], b[t][2]), t


def _moves_of(path):
    """(trajectories, moves records, joint states, fibres) of a log, by stamp."""
    from fps_msgs_py.joints import joint_state_to_angles, joint_trajectory_to_path
    from fps_msgs_py.stamps import stamp_to_ns
    from fps_msgs_py.topics import JOINT_STATES, ROBOT_MOVES, ROBOT_STATUS, ROBOT_TRAJECTORY, SIM_FIBRES

    out = dict(traj={}, moves={}, joints=[], fibres={}, status={})
    with LogReader(path) as r:
        for topic, _, _, msg in r.messages(topics=[ROBOT_TRAJECTORY.name, ROBOT_MOVES.name, JOINT_STATES.name,
                                                   SIM_FIBRES.name, ROBOT_STATUS.name]):
            t = stamp_to_ns(msg.header.stamp)
            if topic == ROBOT_TRAJECTORY.name:
                out["traj"][t] = (joint_trajectory_to_path(msg), list(msg.joint_names[:4]))
            elif topic == ROBOT_MOVES.name:
                out["moves"][t] = ROBOT_MOVES.from_msg(msg)
            elif topic == JOINT_STATES.name:
                out["joints"].append((t, *joint_state_to_angles(msg)))
            elif topic == SIM_FIBRES.name:
                out["fibres"][t] = SIM_FIBRES.from_msg(msg)
            else:
                out["status"][t] = ROBOT_STATUS.from_msg(msg)
    return out


def test_every_field_moves_from_the_fold_and_folds_executed_and_recorded(runs):
    """Issue 13 on topics: per field the robot node publishes the unfold (stamped with the robot
    status it moves to), the FVC correction (issue 14) and the fold; the positioners execute them
    (10 Hz states, the blind-move error at the unfold's end); the summary's move figures are the
    recorded ones; reruns are identical."""
    from fps_coords.instrument import Instrument
    from fps_coords.paths import FOLD_ALPHA, FOLD_BETA
    from fps_msgs_py.flags import MoveKind

    inst = Instrument("APO")
    logs = [_moves_of(res["output"]) for res in runs]
    got = logs[0]
    assert len(got["traj"]) == 6 and sorted(got["traj"]) == sorted(got["moves"])
    kinds = [int(got["moves"][t]["unfold"][0]) for t in sorted(got["moves"])]
    assert kinds == [MoveKind.UNFOLD, MoveKind.CORRECTION, MoveKind.FOLD] * 2
    s = runs[0]["summary"]
    previous_end = None
    for k, t in enumerate(sorted(got["traj"])):
        (ids, ts, a, b), names = got["traj"][t]
        rows = got["moves"][t]
        assert names == [f"{ids[0]}_alpha", f"{ids[0]}_beta", f"{ids[1]}_alpha", f"{ids[1]}_beta"]
        assert ts[-1] == pytest.approx(rows["duration"][0], abs=1e-9)
        end = t + int(round(ts[-1] * 1e9))
        assert t in got["fibres"] and end in got["fibres"], "the positioners took the move and reported its end"
        f = s["fields"][k // 3]
        if kinds[k] == MoveKind.UNFOLD:  # lineage = the robot status it moves to; starts folded
            assert t in got["status"] and int(rows["config_stamp_ns"][0]) == t
            st = got["status"][t]
            go = (st["flags"] == 0) & (rows["status"] == 0)
            # (radians in the message: equal to 1e-9 deg)
            assert np.allclose(a[-1][go], st["alpha"][go], rtol=0, atol=1e-9)
            assert np.allclose(b[-1][go], st["beta"][go], rtol=0, atol=1e-9)
            assert np.allclose(a[0], FOLD_ALPHA, rtol=0, atol=1e-9) and np.allclose(b[0], FOLD_BETA, rtol=0, atol=1e-9)
            assert f["move_unfold_s"] == rows["duration"][0] and f["move_reached"] == int((rows["status"] == 0).sum())
            assert f["move_clearance_mm"] > 0
            # the true fibres at the end: the commanded end pose plus the blind-move error (~50 um RMS)
            fb = got["fibres"][end]
            x0, y0, _ = inst.convert(a[-1], b[-1], from_frame="positioner", to_frame="wok", robot=ids)
            moved = (np.abs(a[-1] - a[0]) + np.abs(b[-1] - b[0])) > 0
            err = np.hypot(fb["x_wok"] - x0, fb["y_wok"] - y0)[moved] * 1e3
            assert 40.0 < np.sqrt(np.mean(err ** 2)) < 60.0
        elif kinds[k] == MoveKind.CORRECTION:  # starts where the unfold ended, the same configuration
            assert t == previous_end and int(rows["config_stamp_ns"][0]) == sorted(got["traj"])[k - 1]
            pa, pb = got["traj"][sorted(got["traj"])[k - 1]][0][2:]
            assert np.allclose(a[0], pa[-1], rtol=0, atol=1e-9) and np.allclose(b[0], pb[-1], rtol=0, atol=1e-9)
            assert 0.0 < np.abs(a[-1] - a[0]).max() < 1.0 and ts[-1] == pytest.approx(1.0)
            assert f["move_arrived_ns"] == end  # the robots are in place once corrected
        else:  # the fold ends folded, the blind-move error included
            assert np.allclose(a[-1], FOLD_ALPHA, rtol=0, atol=1e-9) and np.allclose(b[-1], FOLD_BETA, rtol=0, atol=1e-9)
            assert f["move_fold_s"] == rows["duration"][0]
        previous_end = end
        # joint states every 0.1 s of sim time through the move, in order, ending at its end
        js = [j for j in got["joints"] if t <= j[0] <= end]
        stamps = np.array([j[0] for j in js])
        assert np.all(np.diff(stamps) > 0) and stamps[-1] == end
        inner = stamps[(stamps > t) & (stamps < end)]  # a move may start and end off the 10 Hz grid
        assert np.all(inner % 100_000_000 == 0) and np.all(np.diff(inner) == 100_000_000)
        assert len(stamps) >= int(ts[-1] * 10)
    lines = "\n".join(runs[0]["lines"])
    assert "   moves     id unfold s  fold s" in lines, lines
    for other in logs[1:]:  # processes twice and composed: the same moves and the same true angles
        assert sorted(other["traj"]) == sorted(got["traj"])
        for t in got["traj"]:
            assert all(np.array_equal(x, y) for x, y in zip(other["traj"][t][0], got["traj"][t][0]))
        ends = [t for t in got["fibres"] if t not in got["traj"]]
        for t in ends:
            assert np.array_equal(other["fibres"][t]["alpha"], got["fibres"][t]["alpha"])


def _fvc_of(path):
    """FVC topics of a log: {topic: {stamp: rows}}."""
    from fps_msgs_py.stamps import stamp_to_ns
    from fps_msgs_py.topics import FVC_CENTROIDS, FVC_FIT, FVC_MEASURED, SIM_FVC

    topics = (FVC_CENTROIDS, FVC_FIT, FVC_MEASURED, SIM_FVC)
    out = {t.name: {} for t in topics}
    with LogReader(path) as r:
        for topic, _, _, msg in r.messages(topics=[t.name for t in topics]):
            rows = next(t for t in topics if t.name == topic).from_msg(msg)
            out[topic][stamp_to_ns(msg.header.stamp)] = rows
    return out


def test_the_fvc_loop_corrects_every_field_on_topics(runs):
    """Issue 14 on topics: after each unfold the simulated FVC images the fibres, the FVC node
    measures them (blind ~50 um RMS) and asks for one correction, the robot node moves exactly the
    angles it computed, the second image is within the goal (p90 <= 30 um) -- and against the
    simulation's truth the corrected fibres are within 5 um RMS, p90 8 um. Lineage: the FVC's
    expected angles are the unfold's targets, every message of an image has the image's stamp
    (the end of the move imaged); reruns measure the same."""
    from fps_msgs_py.flags import FVCAction, MoveKind

    got = _moves_of(runs[0]["output"])
    fvc = _fvc_of(runs[0]["output"])
    fits, meas, truth = fvc["/fps/fvc/fit"], fvc["/fps/fvc/measured"], fvc["/fps/sim/fvc"]
    assert sorted(fits) == sorted(meas) == sorted(truth) == sorted(fvc["/fps/fvc/centroids"]) and len(fits) == 4
    stamps = sorted(got["moves"])
    for field in range(2):
        unfold, corr = stamps[3 * field], stamps[3 * field + 1]
        u, c = got["moves"][unfold], got["moves"][corr]
        assert int(u["unfold"][0]) == MoveKind.UNFOLD and int(c["unfold"][0]) == MoveKind.CORRECTION
        image0 = unfold + int(round(u["duration"][0] * 1e9))
        image1 = corr + int(round(c["duration"][0] * 1e9))
        f0, f1 = fits[image0][0], fits[image1][0]
        assert (f0["iteration"], f0["action"], f1["iteration"], f1["action"]) == (0, FVCAction.CORRECT, 1, FVCAction.DONE)
        assert f0["config_stamp_ns"] == f1["config_stamp_ns"] == unfold
        assert f0["move_stamp_ns"] == unfold and f1["move_stamp_ns"] == corr
        m0, m1 = meas[image0], meas[image1]
        assert np.array_equal(m0["expected_alpha"], u["target_alpha"]) and np.array_equal(m0["expected_beta"],
                                                                                           u["target_beta"])
        assert np.array_equal(m0["assigned"] == 1, u["status"] == 0)
        # the correction moved is the FVC's: every robot to new_alpha / new_beta (radians on the wire)
        (_, _, a, b), _ = got["traj"][corr]
        assert np.allclose(a[-1], m0["new_alpha"], rtol=0, atol=1e-9) and np.allclose(b[-1], m0["new_beta"], rtol=0,
                                                                                       atol=1e-9)
        assert np.array_equal(m1["commanded_alpha"], c["target_alpha"])
        assert f0["n_corrected"] == int(m0["correct"].sum()) > 0.9 * f0["n_assigned"]
        assert 40 < f0["rms_um"] < 60 and f0["fiducial_rms_um"] < 4.0 and f0["n_fiducials"] >= 50
        assert f1["p90_um"] <= 30 and f1["rms_um"] < 9.0  # measured: 2.5 um moves + 3 um centroid noise
        assert 0 < f0["n_dark"] < 20  # 1 % of the fibres per image

        def true_offsets(image, m):
            tr = truth[image]
            fib = tr[tr["kind"] == 1]
            order = np.argsort(fib["source_id"])
            k = order[np.searchsorted(fib["source_id"][order], m["positioner_id"])]
            assert np.array_equal(fib["source_id"][k], m["positioner_id"])
            sel = m["assigned"] == 1
            return np.hypot(fib["x_wok"][k] - m["expected_x"], fib["y_wok"][k] - m["expected_y"])[sel] * 1e3

        blind, after = true_offsets(image0, m0), true_offsets(image1, m1)
        assert 40 < np.sqrt(np.mean(blind ** 2)) < 60
        # the dark ones of the first image were not corrected: judge the robots it measured
        seen = np.isfinite(m0["offset_um"][m0["assigned"] == 1])
        assert np.sqrt(np.mean(after[seen] ** 2)) <= 5.0 and np.percentile(after[seen], 90) <= 8.0
    for other in runs[1:]:
        o = _fvc_of(other["output"])["/fps/fvc/measured"]
        assert sorted(o) == sorted(meas)
        for t in meas:
            assert np.array_equal(o[t]["new_alpha"], meas[t]["new_alpha"], equal_nan=True)
            assert np.array_equal(o[t]["offset_um"], meas[t]["offset_um"], equal_nan=True)


def _marked(marker):
    pids = []
    for p in os.listdir("/proc"):
        if p.isdigit():
            try:
                with open(f"/proc/{p}/environ", "rb") as fh:
                    if marker.encode() in fh.read():
                        pids.append(int(p))
            except OSError:
                pass
    return pids


def test_ctrl_c_stops_cleanly(tmp_path):
    marker = f"FPS_NIGHT_TEST={uuid.uuid4().hex}"
    env = child_environment()
    env[marker.split("=")[0]] = marker.split("=")[1]
    out = tmp_path / "night.mcap"
    proc = subprocess.Popen([sys.executable, os.path.join(ROOT, "launch_scripts", "night.py"), SHORT, "-o", str(out)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        if line.startswith("[1/2]") or not line:
            break
    assert lines[-1].startswith("[1/2]"), lines
    proc.send_signal(signal.SIGINT)
    rest, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, rest
    assert "interrupted" in rest and "night short-apo" in rest
    deadline = time.monotonic() + 10
    while _marked(marker) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _marked(marker) == []
    with LogReader(out) as r:
        assert r.has_summary and r.damage is None
        assert sum(1 for _ in r.messages(topics=["/fps/robot/status"])) >= 100


def test_a_broken_robot_is_never_moved_and_is_reported(tmp_path):
    """A plan's broken robot: the robot node keeps it out of the moving set (STUCK in the move
    record, a WARN naming it), the positioners never move it, and the log still audits clean and
    compares to zero."""
    import yaml

    from fps_coords.instrument import Instrument
    from fps_coords.paths import FOLD_ALPHA, FOLD_BETA, PathStatus
    from fps_msgs_py.topics import DIAGNOSTICS

    broken = int(Instrument("APO").robots.positioner_id[100])
    with open(SHORT, encoding="utf-8") as fh:
        doc = yaml.safe_load(fh)
    doc["fields"] = doc["fields"][:1]
    doc["fields"][0]["n_exposures"] = 1
    doc["robots"] = {"broken": [broken]}
    plan = tmp_path / "broken.yaml"
    plan.write_text(yaml.safe_dump(doc), encoding="utf-8")
    res = run_night(str(plan), output=str(tmp_path / "night.mcap"), log=lambda *_: None)
    assert_night_exited_cleanly(res)
    got = _moves_of(res["output"])
    assert len(got["traj"]) == 3  # the unfold, the FVC correction and the fold
    for t, ((ids, _, a, b), _) in got["traj"].items():
        r = int(np.flatnonzero(ids == broken)[0])
        assert np.allclose(a[:, r], FOLD_ALPHA, rtol=0, atol=1e-9) and np.allclose(b[:, r], FOLD_BETA, rtol=0, atol=1e-9)
        assert got["moves"][t]["status"][r] == PathStatus.STUCK
    for t, ids, a, b in got["joints"]:
        r = int(np.flatnonzero(ids == broken)[0])
        assert abs(a[r] - FOLD_ALPHA) < 1e-9 and abs(b[r] - FOLD_BETA) < 1e-9, t
    f = res["summary"]["fields"][0]
    assert f["move_stuck"] == 1 and f["move_moved"]
    said = []
    with LogReader(res["output"]) as r:
        for _, _, _, msg in r.messages(topics=[DIAGNOSTICS.name]):
            said += [s.message for s in msg.status if s.name == "robot: move_robots"]
    assert any(f"{broken}: stuck (broken: never moved)" in m for m in said), said[:3]
    assert audit(res["output"]).ok
    cmp = compare_offline(res["output"])
    assert cmp.ok and cmp.max_deg == 0.0, cmp.lines()


def test_move_figures_agree_in_summary_report_and_move_plot(runs):
    """One log, three readers: the fps-night summary (from the log), the report's table and
    fps-plot move's reader give the same per-field move figures."""
    from fps_coords.plot.logdata import read_night
    from fps_coords.plot.move import read_moves
    from fps_coords.plot.report import figure_rows

    res = runs[0]
    rows = {r["field"]: r for r in figure_rows(read_night(res["output"], snapshots=False))}
    moves = read_moves(res["output"], joint_states=False)
    fields = [f for f in res["summary"]["fields"] if not f["skipped"]]
    assert len(fields) == 2 and all(f["move_moved"] for f in fields)
    for f in fields:
        r = rows[str(f["field_id"])]
        unfold = [m for m in moves if m.field_id == f["field_id"] and m.unfold]
        fold = [m for m in moves if m.field_id == f["field_id"] and m.kind == "fold"]
        assert len(unfold) == len(fold) == 1
        assert r["move_s"] == f"{unfold[0].duration:.2f} / {fold[0].duration:.2f}"
        assert f["move_unfold_s"] == unfold[0].duration and f["move_fold_s"] == fold[0].duration
        assert r["move_robots"] == (f"{int((unfold[0].status == 0).sum())} / {int((unfold[0].status == 2).sum())} / "
                                    f"{int((unfold[0].status == 3).sum())} / {int((unfold[0].status == 4).sum())}")
        assert r["clearance_mm"] == f"{min(unfold[0].min_clearance, fold[0].min_clearance):.3f}"
        line = next(ln for ln in res["lines"] if ln.split()[:2] == [f["name"], str(f["field_id"])] and "." in ln.split()[2])
        assert float(line.split()[2]) == pytest.approx(unfold[0].duration, abs=5e-3)
