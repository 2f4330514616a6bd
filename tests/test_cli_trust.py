"""Command-line tools a new user can trust: ``fps-record --help`` / ``-o FILE``, ``fps-replay
--fast`` delivers every message to a reliable recorder, ``fps-log ... | head`` ends quietly, the
truncated-log error names the command that reads it, ``fps-coords convert`` names a missing
element column and states the fibre it assumes."""

import collections
import os
import signal
import subprocess
import sys
import time

import pytest

from fps_coords import cli as coords_cli
from fps_coords.log import cli as log_cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _env():
    from launch_scripts.launch_suite import child_environment

    return child_environment()


def _log(path, n=3):
    from test_log_format import sample_messages, write_log

    msgs = sample_messages(seed=3, n=n)
    write_log(str(path), msgs)
    return msgs


# ---------------------------------------------------------------- fps-coords convert
def _convert(tmp_path, capsys, text, *args):
    src = tmp_path / "in.csv"
    src.write_text(text)
    code = coords_cli.main(["convert", str(src), "--site", "APO", *args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_convert_without_positioner_id_names_the_column_and_the_flag(tmp_path, capsys):
    code, out, err = _convert(tmp_path, capsys, "x_wok,y_wok\n10,20\n", "--from", "wok", "--to", "positioner")
    assert code == 2 and out == ""
    assert "'positioner_id'" in err and "--robot" in err and "robot=" not in err, err
    code, _, err = _convert(tmp_path, capsys, "x_wok,y_wok\n10,20\n", "--from", "wok", "--to", "guide")
    assert code == 2 and "'gfa_id'" in err and "--gfa" in err, err
    code, _, err = _convert(tmp_path, capsys, "x_wok,y_wok\n10,20\n", "--from", "wok", "--to", "focal")
    assert code == 2 and "--field-ra" in err and "observation=" not in err, err


def test_convert_states_the_fibre_it_assumes(tmp_path, capsys):
    from fps_coords.instrument import Instrument

    inst = Instrument("APO")
    pid = int(inst.robots.positioner_id[0])
    x, y, _ = inst.convert(30.0, 150.0, from_frame="positioner", to_frame="wok", robot=pid, fiber="boss")
    row = f"{float(x)!r},{float(y)!r},{pid}"
    code, out, err = _convert(tmp_path, capsys, f"x_wok,y_wok,positioner_id\n{row}\n", "--from", "wok",
                              "--to", "positioner")
    assert code == 0 and out.startswith("x_wok,y_wok,positioner_id,alpha,beta,ok"), err
    assert out.splitlines()[1].endswith(",1")  # reachable: a real answer, not nan
    assert "no 'fiber_type'" in err and "boss" in err, err
    for extra, text in (((), f"x_wok,y_wok,positioner_id,fiber_type\n{row},boss\n"),
                        (("--fiber", "boss"), f"x_wok,y_wok,positioner_id\n{row}\n")):
        code, out2, err = _convert(tmp_path, capsys, text, "--from", "wok", "--to", "positioner", *extra)
        assert code == 0 and "fiber" not in err, err
        assert out2.splitlines()[1].split(",")[-3:] == out.splitlines()[1].split(",")[-3:]  # the same boss result


# ---------------------------------------------------------------- fps-log
def test_truncated_log_error_names_the_recover_command(tmp_path, capsys):
    path = tmp_path / "a.mcap"
    _log(path)
    data = path.read_bytes()
    off = 8  # after the magic: records are opcode (1 byte), length (8 bytes), body
    while data[off] != 0x06:  # to the first chunk
        off += 9 + int.from_bytes(data[off + 1:off + 9], "little")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: off + 9 + int.from_bytes(data[off + 1:off + 9], "little") // 2])  # in its middle
    assert log_cli.main(["inspect", str(cut)]) == 2
    err = capsys.readouterr().err
    assert f"'fps-log inspect --recover {cut}'" in err and "LogReader(" not in err, err
    assert log_cli.main(["inspect", "--recover", str(cut)]) == 0
    assert "DAMAGED" in capsys.readouterr().out


@pytest.mark.parametrize("command", [["inspect"], ["export", "/fps/robot/commands"]])
def test_closed_stdout_ends_quietly(tmp_path, command):
    """``fps-log ... | head``: the reader is gone before fps-log writes; no traceback, exit 141."""
    path = tmp_path / "a.mcap"
    _log(path)
    r, w = os.pipe()
    os.close(r)  # like head having exited: every write to w is EPIPE
    try:
        proc = subprocess.run([sys.executable, "-m", "fps_coords.log.cli", command[0], str(path), *command[1:]],
                              stdout=w, stderr=subprocess.PIPE, text=True, timeout=120, cwd=ROOT)
    finally:
        os.close(w)
    assert proc.returncode == log_cli.EXIT_BROKEN_PIPE, proc.stderr
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr


# ---------------------------------------------------------------- ROS from here on
rclpy = pytest.importorskip("rclpy")

from fps_coords.log.reader import LogReader  # noqa: E402


def _start(args, cwd, **kw):
    return subprocess.Popen([sys.executable, "-m", *args], env=_env(), cwd=cwd, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _finish(proc, sig=signal.SIGINT, timeout=30):
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate(timeout=10)
        raise AssertionError(f"{proc.args} still running {timeout} s after {sig!r}; killed:\n{err}") from None
    return proc.returncode, out, err


def _count(path):
    try:
        return sum(1 for _ in LogReader(str(path), recover=True).messages(raw=True))
    except Exception:  # noqa: BLE001 - a file another process is writing
        return -1


def test_record_help_prints_help_and_records_nothing(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "fps_coords.nodes.recorder", "--help"], env=_env(), cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage: fps-record") and "-o FILE, --output FILE" in proc.stdout
    assert list(tmp_path.iterdir()) == []  # no recording started
    bad = subprocess.run([sys.executable, "-m", "fps_coords.nodes.recorder", "night.mcap"], env=_env(), cwd=tmp_path,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "unrecognized arguments: night.mcap" in bad.stderr and not list(tmp_path.iterdir())


def test_record_output_option_writes_that_file(tmp_path):
    from rclpy.executors import SingleThreadedExecutor

    from fps_msgs_py.topics import BORESIGHT
    from test_log_format import sample_messages

    msg = next(m for t, m in sample_messages(seed=2, n=1) if t == BORESIGHT.name)
    out = tmp_path / "sub" / "mine.mcap"
    out.parent.mkdir()
    rec = _start(["fps_coords.nodes.recorder", "-o", str(out), "--topics", BORESIGHT.name], tmp_path)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("trust_pub", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        pub = node.create_publisher(BORESIGHT.msg_type, BORESIGHT.name, BORESIGHT.publisher_qos)
        pub.publish(msg)  # latched: the recorder gets it when it matches
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and _count(out) < 1 and rec.poll() is None:
            ex.spin_once(timeout_sec=0.1)
        assert _count(out) >= 1, f"nothing recorded in {out}; recorder: {rec.poll()}"
    finally:
        code, _, err = _finish(rec)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert code == 0, err
    r = LogReader(str(out))
    assert r.has_summary and {t.name: t.count for t in r.topics()} == {BORESIGHT.name: 1}
    assert [p.name for p in tmp_path.iterdir()] == ["sub"]  # not fps-<UTC>.mcap beside it


def test_fast_replay_delivers_every_message_to_a_reliable_recorder(tmp_path):
    from fps_msgs_py.topics import TOPICS

    src = tmp_path / "src.mcap"
    msgs = _log(src, n=150)  # bursts of 150 per topic, well past a volatile depth of 10 or a latched 1
    sent = collections.Counter(t for t, _ in msgs)
    reliable = {t for t in sent if TOPICS[t].qos.reliability.name == "RELIABLE"}
    assert len(reliable) >= 4 and sent[min(reliable)] >= 150
    again = tmp_path / "again.mcap"
    rec = _start(["fps_coords.nodes.recorder", "-o", str(again)], tmp_path)
    try:
        player = subprocess.run([sys.executable, "-m", "fps_coords.nodes.player", str(src), "--fast",
                                 "--wait-subscribers", "20"], env=_env(), cwd=tmp_path, capture_output=True,
                                text=True, timeout=300)
        assert player.returncode == 0, player.stderr
        assert "NOT acknowledged" not in player.stderr
        want = sum(sent[t] for t in reliable)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and _count(again) < want:
            time.sleep(0.2)  # polling a file another process writes: nothing to wait on
    finally:
        code, _, err = _finish(rec)
    assert code == 0, err
    got = collections.Counter(m.topic for m in LogReader(str(again)).messages(raw=True))
    assert {t: got[t] for t in reliable} == {t: sent[t] for t in reliable}, player.stderr
