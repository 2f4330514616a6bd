"""Hosts apart: the node suite on two network hosts (namespaces joined by one veth link), DDS
discovery across the link, the link cut and restored.

Host a: design, pointing (5 Hz, wall clock), field, and a probe counting boresights.
Host b: robot and a probe counting robot commands: wok targets cross the link a -> b.
The link is cut for CUT_S seconds and restored; the suite must resume (commands stamped after
the restore arrive within RESUME_S) and the test reports what was lost: boresights published
during the outage vs commands for them received.

Skips where network namespaces are not permitted (not root / no CAP_NET_ADMIN). The namespaces
and processes are removed in a finally block even on failure.
"""

import json
import os
import sys
import time

import pytest

pytest.importorskip("rclpy")

from netns import Hosts, netns_unavailable  # noqa: E402  (tests/ is on sys.path under pytest)

from launch_scripts.launch_suite import child_environment, node_command  # noqa: E402

CUT_S = 8.0
MAX_AGE_S = 1.0  # the robot node's max_input_age_s here: 5 boresight periods
RESUME_S = 15.0
RATE_HZ = 5.0
PROBE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "netns", "probe.py")

_reason = netns_unavailable()
pytestmark = [pytest.mark.slow, pytest.mark.skipif(_reason is not None, reason=str(_reason))]


def _read(path, topic):
    rows = []
    try:
        with open(path) as fh:
            for line in fh:
                parts = line.split()
                if len(parts) == 3 and parts[0] == topic:
                    rows.append((int(parts[1]), int(parts[2])))
    except FileNotFoundError:
        pass
    return rows


_CONNECT = """
import errno, socket, sys
s = socket.socket(); s.settimeout(2)
try:
    s.connect((sys.argv[1], 9))
    print("reachable")
except ConnectionRefusedError:
    print("reachable")  # a host answered
except OSError as e:
    print("unreachable" if e.errno in (errno.ENETUNREACH, errno.EHOSTUNREACH) else f"other {e}")
"""


def _reach(hosts, host, addr):
    return hosts.run(host, sys.executable, "-c", _CONNECT, addr, check=False).stdout.strip()


def _wait(pred, timeout, what, procs):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        dead = [p.args for p in procs if p.poll() is not None]
        assert not dead, f"process died while waiting for {what}: {dead}"
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def test_suite_across_two_hosts_survives_a_link_cut(tmp_path):
    env = child_environment()
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"  # LOCALHOST would not cross the namespaces
    env.pop("ROS_STATIC_PEERS", None)
    bs_file, cmd_file = str(tmp_path / "a_boresight.txt"), str(tmp_path / "b_commands.txt")
    with Hosts() as hosts:
        # nothing but the private link and multicast on it: no default route, no other interface
        for h in ("a", "b"):
            routes = hosts.routes(h)
            assert "default" not in routes, routes
            links = hosts.run(h, "ip", "-o", "link", "show").stdout
            assert len(links.strip().splitlines()) == 2, links  # lo + one veth end
            assert _reach(hosts, h, "1.1.1.1") == "unreachable"
            assert _reach(hosts, h, "8.8.8.8") == "unreachable"
        assert _reach(hosts, "a", hosts.addr["b"]) == "reachable"

        logs = open(tmp_path / "nodes.log", "w")
        try:
            for name, params in (("design", {}), ("pointing", {"rate_hz": RATE_HZ}), ("field", {})):
                hosts.start("a", node_command(name, params, python=sys.executable), env, logs)
            hosts.start("a", [sys.executable, PROBE, bs_file, "/fps/boresight"], env, logs)
            hosts.start("b", node_command("robot", {"max_input_age_s": MAX_AGE_S}, python=sys.executable), env, logs)
            hosts.start("b", [sys.executable, PROBE, cmd_file, "/fps/robot/commands"], env, logs)

            t_start = time.monotonic()
            _wait(lambda: len(_read(cmd_file, "/fps/robot/commands")) >= 5, 90.0,
                  "robot commands on host b from the field node on host a", hosts.procs)
            first_s = time.monotonic() - t_start
            time.sleep(3.0)

            cut_wall = time.time_ns()
            hosts.cut()
            time.sleep(CUT_S)
            hosts.restore()
            restore_wall = time.time_ns()

            def resumed():
                return [r for r in _read(cmd_file, "/fps/robot/commands") if r[0] > restore_wall]
            _wait(resumed, RESUME_S, f"commands stamped after the link came back (within {RESUME_S} s)", hosts.procs)
            resume_s = (resumed()[0][1] - restore_wall) / 1e9
            time.sleep(3.0)
        finally:
            codes = hosts.stop()
            logs.close()

    bs = _read(bs_file, "/fps/boresight")
    cmds = _read(cmd_file, "/fps/robot/commands")
    cmd_stamps = {s for s, _ in cmds}
    during = [s for s, _ in bs if cut_wall <= s <= restore_wall]
    answered = [s for s in during if s in cmd_stamps]
    late = [(s, r) for s, r in cmds if cut_wall <= s <= restore_wall]
    # commands made from outage-era wok tables: stamped in the outage, acted on only after the restore
    # when already older than max_input_age_s (the probe receives a command ms after the robot node
    # computed it: 0.5 s of margin for that)
    stale = [(s, r) for s, r in late if (r - s) / 1e9 > MAX_AGE_S + 0.5]
    report = dict(first_commands_s=round(first_s, 2), cut_s=CUT_S, resume_s=round(resume_s, 2),
                  boresights_total=len(bs), commands_total=len(cmds), boresights_during_cut=len(during),
                  commands_for_them=len(answered), lost=len(during) - len(answered),
                  delivered_late_after_restore=len([1 for s, r in late if r > restore_wall]),
                  commands_from_outage_era_tables=len(stale), exit_codes=codes)
    print("\n[netns] " + json.dumps(report))
    (tmp_path / "netns_report.json").write_text(json.dumps(report))
    assert len(during) >= CUT_S * RATE_HZ * 0.8, "pointing on host a should not notice the cut"
    assert resume_s < RESUME_S
    assert stale == [], f"{len(stale)} commands made from outage-era wok tables (max_input_age_s {MAX_AGE_S} s)"
    assert all(c == 0 for c in codes), codes
