"""Helpers of the network-namespace tests: separate "hosts" on this machine joined by a veth pair.

Each host is a network namespace with only ``lo`` and one end of a veth pair, addressed in
10.23.0.0/24; the only other route is multicast (224.0.0.0/4) on that veth, so DDS discovery
(``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``) works between the hosts and nothing can reach a real
interface. Needs root / CAP_NET_ADMIN: :func:`netns_unavailable` says why not.
"""

import os
import signal
import subprocess
import time

SUBNET = "10.23.0"


def _ip(*args, check=True):
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10, check=check)


def netns_unavailable():
    """None if network namespaces can be made here, else the reason."""
    if os.geteuid() != 0:
        return "network namespaces need root (CAP_NET_ADMIN)"
    name = f"fpsprobe{os.getpid()}"
    try:
        r = _ip("netns", "add", name, check=False)
    except (OSError, subprocess.SubprocessError) as exc:
        return f"'ip netns' unavailable: {exc}"
    if r.returncode != 0:
        return f"'ip netns add' not permitted: {r.stderr.strip()}"
    _ip("netns", "del", name, check=False)
    return None


class Hosts:
    """Two hosts ``a`` and ``b`` (namespaces) on one veth link; a context manager that always cleans up.

    ``exec(host, argv)`` is the argv running ``argv`` inside a host; ``cut()`` / ``restore()`` take
    the link down / up (host a's end).
    """

    def __init__(self, tag=None):
        tag = tag or str(os.getpid())
        self.ns = {"a": f"fpsA{tag}", "b": f"fpsB{tag}"}
        self.veth = {"a": f"fva{tag}"[:15], "b": f"fvb{tag}"[:15]}
        self.addr = {"a": f"{SUBNET}.1", "b": f"{SUBNET}.2"}
        self.procs = []

    def __enter__(self):
        try:
            for h, ns in self.ns.items():
                _ip("netns", "add", ns)
            _ip("link", "add", self.veth["a"], "type", "veth", "peer", "name", self.veth["b"])
            for h, ns in self.ns.items():
                _ip("link", "set", self.veth[h], "netns", ns)
                self.run(h, "ip", "link", "set", "lo", "up")
                self.run(h, "ip", "addr", "add", f"{self.addr[h]}/24", "dev", self.veth[h])
                self.run(h, "ip", "link", "set", self.veth[h], "up")
                self.run(h, "ip", "route", "add", "224.0.0.0/4", "dev", self.veth[h])
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def exec(self, host, argv):
        return ["ip", "netns", "exec", self.ns[host], *argv]

    def run(self, host, *argv, check=True):
        return subprocess.run(self.exec(host, argv), capture_output=True, text=True, timeout=10, check=check)

    def start(self, host, argv, env, log):
        p = subprocess.Popen(self.exec(host, argv), env=env, stdout=log, stderr=subprocess.STDOUT,
                             start_new_session=True)
        self.procs.append(p)
        return p

    def cut(self):
        self.run("a", "ip", "link", "set", self.veth["a"], "down")

    def restore(self):
        self.run("a", "ip", "link", "set", self.veth["a"], "up")
        self.run("a", "ip", "route", "replace", "224.0.0.0/4", "dev", self.veth["a"])

    def routes(self, host):
        return self.run(host, "ip", "route", "show", "table", "all").stdout

    def stop(self, timeout=10.0):
        """SIGINT every process, then SIGKILL what is left; return exit codes."""
        for p in self.procs:
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + timeout
        for p in self.procs:
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(5)
        return [p.returncode for p in self.procs]

    def __exit__(self, *exc):
        self.stop()
        for ns in self.ns.values():
            _ip("netns", "del", ns, check=False)  # deletes the veth ends inside too
        _ip("link", "del", self.veth["a"], check=False)
        return False
