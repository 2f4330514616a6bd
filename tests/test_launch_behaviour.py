"""``fps-launch`` behaves like ``ros2 launch``: a node that exits by itself is named with its exit
code at once and shuts the suite down (exit 1), ``--respawn`` starts it again after the delay, a
deliberate stop/restart is not an exit, and ``-p node.param=value`` is typed by the parameter's
declared type (an integer for a double works). Real processes; deadline loops only."""

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from launch_scripts.launch_suite import (_parse_params, coerce_parameter, declared_parameters, launch,  # noqa: E402
                                         node_command, ParameterTypeError)

from fps_coords.nodes import NODE_NAMES  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAUNCHER = os.path.join(ROOT, "launch_scripts", "launch_suite.py")


# ---------------------------------------------------------------- typing of -p overrides (no ROS)
def test_integer_override_of_a_double_parameter_becomes_a_double():
    params = _parse_params(["pointing.rate_hz=10", "pointing.field_id=7", "use_sim_time=true"], ["pointing", "field"])
    assert params == {"pointing": {"rate_hz": 10.0, "field_id": 7, "use_sim_time": True},
                      "field": {"use_sim_time": True}}
    assert type(params["pointing"]["rate_hz"]) is float and type(params["pointing"]["field_id"]) is int
    cmd = node_command("pointing", params["pointing"])
    assert "rate_hz:=10.0" in cmd and "field_id:=7" in cmd


def test_overrides_follow_the_declared_type_or_are_refused():
    # text for a string parameter stays text, even when YAML would read a number or a boolean
    assert _parse_params(["design.design_file=2026", "pointing.site=yes"], ["design", "pointing"]) == \
        {"design": {"design_file": "2026"}, "pointing": {"site": "yes"}}
    # arrays: element type too
    assert _parse_params(["camera.truth_scale=[1, 1.0001]"], ["camera"]) == {"camera": {"truth_scale": [1.0, 1.0001]}}
    assert _parse_params(["robot.buffer_override_ids=[3, 4]"], ["robot"]) == {"robot": {"buffer_override_ids": [3, 4]}}
    for item, words in (("pointing.rate_hz=fast", ("rate_hz", "double")),
                        ("pointing.field_id=2.5", ("field_id", "integer")),
                        ("camera.truth_scale=1", ("truth_scale", "double array")),
                        ("pointing.use_sim_time=maybe", ("use_sim_time", "bool"))):
        with pytest.raises(SystemExit) as err:
            _parse_params([item], ["pointing", "camera"])
        assert all(w in str(err.value) for w in words), str(err.value)
    with pytest.raises(ParameterTypeError):
        coerce_parameter("pointing", "rate_hz", True, "true", "double")  # a bool is not a number here


def test_launcher_refuses_a_mistyped_override_before_starting_anything():
    proc = subprocess.run([sys.executable, LAUNCHER, "pointing", "-p", "pointing.rate_hz=fast"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "rate_hz is declared as double" in proc.stderr


def test_unknown_override_is_warned_about():
    warnings = []
    _parse_params(["pointing.rate=10"], ["pointing"], warn=warnings.append)
    assert len(warnings) == 1 and "no parameter 'rate'" in warnings[0] and "rate_hz" in warnings[0]


# ---------------------------------------------------------------- ROS from here on
rclpy = pytest.importorskip("rclpy")

from nodes_helpers import Probe  # noqa: E402

from fps_msgs_py.stamps import stamp_to_ns  # noqa: E402
from fps_msgs_py.topics import BORESIGHT  # noqa: E402
from launch_scripts.launch_suite import child_environment  # noqa: E402

_ROS_TYPES = {1: "bool", 2: "integer", 3: "double", 4: "string", 6: "bool_array", 7: "integer_array",
              8: "double_array", 9: "string_array"}


def test_declared_types_are_the_ones_the_nodes_declare():
    """The launcher's source scan agrees with every parameter of every real node (name and type)."""
    import importlib

    from fps_coords.nodes.compose import NODE_CLASSES

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        for name in NODE_NAMES:
            node = getattr(importlib.import_module(f"fps_coords.nodes.{name}"), NODE_CLASSES[name])(context=ctx)
            try:
                real = {p: _ROS_TYPES[v.type_.value] for p, v in node._parameters.items()}
            finally:
                node.destroy_node()
            assert declared_parameters(name) == real, name
    finally:
        rclpy.try_shutdown(context=ctx)


class Launcher:
    """``fps-launch`` as a subprocess; every stderr line kept with its monotonic arrival time."""

    def __init__(self, *args):
        self.proc = subprocess.Popen([sys.executable, LAUNCHER, *args], env=child_environment(),
                                     start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True)
        self.lines = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.append((time.monotonic(), line.rstrip("\n")))

    def line(self, text, timeout, probe=None):
        """(arrival time, line) of the first stderr line containing ``text``, waiting up to ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            hit = next(((t, l) for t, l in list(self.lines) if text in l), None)
            if hit is not None:
                return hit
            if probe is not None:
                probe.executor.spin_once(timeout_sec=0.05)
            else:
                time.sleep(0.05)
        raise AssertionError(f"no line with {text!r} in {timeout} s; stderr:\n" +
                             "\n".join(l for _, l in self.lines[-40:]))

    def children(self):
        """{node name: pid} of the launcher's node processes (by their ``-m fps_coords.nodes.<name>``)."""
        out = {}
        for entry in os.listdir("/proc"):
            if not entry.isdigit():
                continue
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
                with open(f"/proc/{entry}/cmdline", "rb") as fh:
                    argv = fh.read().decode().split("\0")
            except (OSError, IndexError, ValueError):
                continue
            if ppid == self.proc.pid and "-m" in argv:
                out[argv[argv.index("-m") + 1].rsplit(".", 1)[-1]] = int(entry)
        return out

    def wait_children(self, names, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            kids = self.children()
            if set(names) <= set(kids):
                return kids
            time.sleep(0.05)
        raise AssertionError(f"node processes {names} not all started in {timeout} s: {self.children()}")

    def close(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=10)
        self._reader.join(timeout=10)
        self.proc.stderr.close()


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _wait_gone(pids, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.05)
    return [p for p in pids if _alive(p)]


def test_node_failing_at_start_shuts_the_suite_down_and_names_it():
    # rate_hz=-1 is refused by the pointing node's own check: it exits 1 at start-up
    la = Launcher("design", "pointing", "-p", "pointing.rate_hz=-1")
    try:
        code = la.proc.wait(timeout=60)  # no signal sent: the launcher stops by itself
        la._reader.join(timeout=10)
        text = "\n".join(l for _, l in la.lines)
        assert code == 1, text
        assert "fps-launch: node pointing exited with code 1; shutting the suite down" in text
        assert "node design" not in text, text  # design was fine and stopped by the suite
    finally:
        la.close()


def test_node_dying_mid_run_is_reported_at_once_and_stops_the_suite():
    probe = Probe()
    la = Launcher("design", "pointing", "-p", "pointing.rate_hz=5")
    try:
        probe.spin_until(lambda: len(probe.msgs[BORESIGHT.name]) >= 2, 30.0, "boresights of the launched pointing")
        kids = la.wait_children(["design", "pointing"], 10.0)
        killed = time.monotonic()
        os.kill(kids["pointing"], signal.SIGKILL)
        t, _ = la.line("node pointing was killed by SIGKILL (exit code -9); shutting the suite down", 10.0)
        assert t - killed < 1.0, f"reported {t - killed:.2f} s after the kill"
        assert la.proc.wait(timeout=30) == 1
        assert not _wait_gone([kids["design"]], 10.0), "design still running after the suite shut down"
    finally:
        la.close()
        probe.close()


def test_respawned_node_comes_back_and_int_rate_is_a_double():
    probe = Probe()
    la = Launcher("design", "pointing", "--respawn", "pointing", "--respawn-delay", "0.5",
                  "-p", "pointing.rate_hz=10")  # an int for a double parameter
    try:
        probe.spin_until(lambda: len(probe.msgs[BORESIGHT.name]) >= 12, 30.0, "a dozen boresights at 10 Hz")
        stamps = sorted(stamp_to_ns(m.header.stamp) for m in probe.msgs[BORESIGHT.name])
        gaps = sorted(b - a for a, b in zip(stamps, stamps[1:]))
        assert abs(gaps[len(gaps) // 2] / 1e9 - 0.1) < 0.01, gaps  # 10 Hz, not the 1 Hz default
        kids = la.wait_children(["design", "pointing"], 10.0)
        os.kill(kids["pointing"], signal.SIGKILL)
        la.line("node pointing was killed by SIGKILL (exit code -9); respawning in 0.5 s", 5.0, probe)
        t_back, _ = la.line("node pointing respawned (#1", 10.0, probe)
        n_before = len(probe.msgs[BORESIGHT.name])
        probe.spin_until(lambda: len(probe.msgs[BORESIGHT.name]) >= n_before + 5, 30.0,
                         "boresights from the respawned pointing")
        new = la.wait_children(["pointing"], 5.0)
        assert new["pointing"] != kids["pointing"] and _alive(new["design"]) and new["design"] == kids["design"]
        assert la.proc.poll() is None, "the launcher stopped although pointing is respawned"
        la.proc.send_signal(signal.SIGINT)
        assert la.proc.wait(timeout=30) == 0
    finally:
        la.close()
        probe.close()


def test_deliberate_restart_and_stop_are_not_unexpected_exits():
    s = launch(["pointing"], {"pointing": {"rate_hz": 5.0}}, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    stop, result, reports, calls = threading.Event(), [], [], []
    check = s.check
    s.check = lambda now=None: calls.append(now) or check(now)  # counts the supervision turns
    th = threading.Thread(target=lambda: result.append(s.supervise(stop, period=0.05, report=reports.append)))
    probe = Probe()
    th.start()
    try:
        # each time up and publishing first, so SIGINT meets its handler (not Python still starting)
        probe.spin_until(lambda: probe.msgs[BORESIGHT.name], 30.0, "a boresight of the launched pointing")
        assert s.restart("pointing") == 0
        probe.msgs[BORESIGHT.name].clear()
        probe.spin_until(lambda: probe.msgs[BORESIGHT.name], 30.0, "a boresight of the restarted pointing")
        assert s.stop("pointing") == 0
        checks = len(calls)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and len(calls) < checks + 5:  # supervision turns with pointing stopped
            th.join(timeout=0.05)
        assert len(calls) >= checks + 5
        assert th.is_alive() and s.exits == [] and reports == []
        s.start("pointing")
        os.killpg(s.processes["pointing"].pid, signal.SIGKILL)  # not the suite's doing
        th.join(timeout=10)
        assert not th.is_alive()
        (ev,) = result
        assert (ev.name, ev.code) == ("pointing", -9), ev
        assert reports == ["node pointing was killed by SIGKILL (exit code -9); shutting the suite down"]
    finally:
        stop.set()
        th.join(timeout=10)
        s.shutdown()
        probe.close()


def wait_for_line(path, suite, name, line, timeout=30.0):
    """Until the node log at ``path`` has ``line``; fails if process ``name`` of ``suite`` exits first."""
    deadline = time.monotonic() + timeout
    while line not in path.read_text() and time.monotonic() < deadline:
        assert suite.processes[name].poll() is None, path.read_text()
        time.sleep(0.05)
    assert line in path.read_text(), f"the probe node did not start in {timeout:g} s"


_HANGING_NODE = r'''
import sys, time
from rclpy.node import Node
from fps_coords.nodes import _ros
class Stuck(Node):
    def __init__(self):
        super().__init__("fps_stuck_probe")
        print("stuck probe up", flush=True)
    def destroy_node(self):  # a teardown that never ends
        while True:
            time.sleep(0.1)
_ros.run(Stuck, sys.argv)
'''


def test_a_node_that_will_not_stop_dumps_its_stacks_before_the_sigkill(tmp_path):
    from launch_scripts.launch_suite import Suite

    path = tmp_path / "nodes.log"
    with open(path, "w", encoding="utf-8") as log:
        suite = Suite({"stuck": [sys.executable, "-c", _HANGING_NODE]}, stdout=log, stderr=log,
                      term_after=1.0, kill_after=1.0)
        wait_for_line(path, suite, "stuck", "stuck probe up")
        codes = suite.shutdown()
    text = path.read_text()
    assert codes == {"stuck": -signal.SIGKILL}, (codes, text)
    assert "launcher: stuck still running 2 s after the stop signal: stacks requested (SIGUSR1), then SIGKILL" in text
    dump = text.split("stacks requested", 1)[1]
    assert "in destroy_node" in dump and "_ros.py" in dump, text  # where it was stuck, from the node itself


_MIDDLEWARE_STUCK_NODE = r'''
import sys, time
import rclpy.node
from fps_coords.nodes import _ros
class Probe(_ros.FPSNode):
    def __init__(self):
        super().__init__("fps_teardown_probe")
        print("teardown probe up", flush=True)
def stuck(self):  # stands in for rcl's node fini never returning
    print("in rclpy teardown", flush=True)
    if HOLD_GIL:  # as rclpy's C++ teardown does: no Python thread can run meanwhile
        import ctypes
        ctypes.PyDLL(None).sleep(60)
    while True:
        time.sleep(0.1)
rclpy.node.Node.destroy_node = stuck
_ros.run(Probe, sys.argv)
'''


@pytest.mark.parametrize("hold_gil", [False, True], ids=["gil-free", "gil-held"])
def test_a_middleware_teardown_that_hangs_is_bounded_and_said(tmp_path, hold_gil):
    """FPSNode's own closing runs in full; the rclpy/DDS teardown after it is cut at
    TEARDOWN_LIMIT_S with a line naming the node, the process exits 0 before the launcher's
    SIGTERM, and the slow-teardown stack dump shows where it was; also when the stuck teardown
    holds the GIL (the CI case: a Python watchdog thread never woke)."""
    from launch_scripts.launch_suite import Suite

    from fps_coords.nodes._ros import TEARDOWN_LIMIT_S

    path = tmp_path / "nodes.log"
    with open(path, "w", encoding="utf-8") as log:
        node = f"HOLD_GIL = {hold_gil}\n" + _MIDDLEWARE_STUCK_NODE
        suite = Suite({"probe": [sys.executable, "-c", node]}, stdout=log, stderr=log)
        wait_for_line(path, suite, "probe", "teardown probe up")
        t0 = time.monotonic()
        codes = suite.shutdown()
        took = time.monotonic() - t0
    text = path.read_text()
    assert codes == {"probe": 0}, (codes, text)
    assert TEARDOWN_LIMIT_S <= took < suite.term_after, (took, text)  # bounded, and before any SIGTERM
    assert "in rclpy teardown" in text and "still running" not in text, text
    assert "fps_teardown_probe: ROS middleware teardown did not finish in 4 s (stacks above): exiting without it" in text
    assert "in stuck" in text.split("Timeout (0:00:03)!", 1)[1], text
