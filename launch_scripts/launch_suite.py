"""Start a chosen set of fps_coords nodes, as separate processes or composed in one.

    python launch_scripts/launch_suite.py design pointing field robot guider camera
    python launch_scripts/launch_suite.py --compose            # all nodes, one process, one executor
    python launch_scripts/launch_suite.py pointing -p pointing.rate_hz=10 -p use_sim_time=true

Each node process is ``<python> -m fps_coords.nodes.<name> --ros-args --params-file
config/nodes/<name>.yaml -p k:=v ...`` started in its own session; the environment is
``os.environ`` plus the project's ROS defaults (LOCALHOST discovery, Fast DDS profile) where the
user has not set them. SIGINT/SIGTERM are forwarded as SIGINT; a process still running after
``term_after`` s gets SIGTERM, after ``kill_after`` s more SIGKILL. Exit code 0 when every node
exited 0.
"""

import argparse
import os
import signal
import subprocess
import sys
import threading
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
_ROOT = os.path.dirname(_HERE)
if _ROOT not in sys.path:  # run as a script from a checkout
    sys.path.insert(0, _ROOT)

from fps_coords.nodes import NODE_NAMES  # noqa: E402
from fps_msgs_py.env import configure_ros_environment  # noqa: E402


def default_params_dir():
    from fps_coords.config import config_dir

    return os.path.join(str(config_dir()), "nodes")


def format_value(v):
    """A parameter value as ``-p`` text (floats keep their decimal point so they stay doubles)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if ("." in repr(v) or "e" in repr(v) or "n" in repr(v)) else repr(v) + ".0"
    return str(v)


def node_command(name, params=None, params_dir=None, python=None):
    """argv of one node process."""
    if name not in NODE_NAMES:
        raise ValueError(f"unknown node {name!r}; choose from {list(NODE_NAMES)}")
    params_dir = default_params_dir() if params_dir is None else params_dir
    cmd = [python or sys.executable, "-m", f"fps_coords.nodes.{name}", "--ros-args"]
    path = os.path.join(params_dir, f"{name}.yaml")
    if os.path.exists(path):
        cmd += ["--params-file", path]
    for k, v in (params or {}).items():
        cmd += ["-p", f"{k}:={format_value(v)}"]
    return cmd


def compose_command(names, params=None, params_dir=None, python=None):
    """argv of the composition process (every node on one SingleThreadedExecutor); per-node
    ``params`` travel as JSON and become each node's own parameter overrides."""
    import json

    cmd = [python or sys.executable, "-m", "fps_coords.nodes.compose", *names]
    if params_dir is not None:
        cmd += ["--params-dir", params_dir]
    params = {n: v for n, v in (params or {}).items() if v}
    if params:
        cmd += ["--params-json", json.dumps(params)]
    return cmd


def child_environment(env=None):
    """``os.environ`` (or ``env``) copy with the ROS defaults filled in and unbuffered output."""
    out = dict(os.environ if env is None else env)
    configure_ros_environment(out)
    out.setdefault("PYTHONUNBUFFERED", "1")
    return out


class Suite:
    """Running node processes: ``processes`` {name: Popen}; :meth:`restart`, :meth:`shutdown`."""

    def __init__(self, commands, env=None, stdout=None, stderr=None, term_after=5.0, kill_after=3.0):
        self.commands = dict(commands)
        self.env = child_environment(env)
        self.stdout, self.stderr = stdout, stderr
        self.term_after, self.kill_after = term_after, kill_after
        self.processes = {}
        self.returncodes = {}
        for name in self.commands:
            self.start(name)

    def start(self, name):
        self.processes[name] = subprocess.Popen(self.commands[name], env=self.env, start_new_session=True,
                                                stdout=self.stdout, stderr=self.stderr)
        return self.processes[name]

    def stop(self, name, sig=signal.SIGINT):
        """Stop one process (SIGINT, then SIGTERM, then SIGKILL); returns its exit code."""
        return self._stop({name: self.processes[name]}, sig)[name]

    def restart(self, name):
        code = self.stop(name)
        self.start(name)
        return code

    def poll(self):
        return {n: p.poll() for n, p in self.processes.items()}

    def _stop(self, procs, sig):
        for p in procs.values():
            if p.poll() is None:
                try:
                    p.send_signal(sig)
                except ProcessLookupError:
                    pass
        for wait, nxt in ((self.term_after, signal.SIGTERM), (self.kill_after, signal.SIGKILL), (5.0, None)):
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and any(p.poll() is None for p in procs.values()):
                time.sleep(0.02)
            alive = [p for p in procs.values() if p.poll() is None]
            if not alive or nxt is None:
                break
            for p in alive:
                try:
                    os.killpg(p.pid, nxt)  # its own session: take any children with it
                except ProcessLookupError:
                    pass
        codes = {n: p.wait(timeout=5.0) for n, p in procs.items()}
        self.returncodes.update(codes)
        return codes

    def shutdown(self, sig=signal.SIGINT):
        """Stop every process; returns {name: exit code}."""
        return self._stop(self.processes, sig)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.shutdown()


def launch(nodes=NODE_NAMES, params=None, *, compose=False, params_dir=None, env=None, stdout=None, stderr=None,
           python=None):
    """Start ``nodes`` (names from fps_coords.nodes.NODE_NAMES); ``params`` {node: {param: value}}
    overrides the YAML in ``params_dir`` (default config/nodes). ``compose=True``: one process,
    one SingleThreadedExecutor, named ``"compose"``. Returns a :class:`Suite`."""
    nodes = list(nodes)
    for n in nodes:
        if n not in NODE_NAMES:
            raise ValueError(f"unknown node {n!r}; choose from {list(NODE_NAMES)}")
    params = params or {}
    if compose:
        commands = {"compose": compose_command(nodes, {n: params.get(n, {}) for n in nodes}, params_dir, python)}
    else:
        commands = {n: node_command(n, params.get(n), params_dir, python) for n in nodes}
    return Suite(commands, env=env, stdout=stdout, stderr=stderr)


def _parse_params(items, nodes):
    out = {n: {} for n in nodes}
    for item in items:
        key, _, text = item.partition("=")
        if not _:
            raise SystemExit(f"-p {item!r}: expected [node.]name=value")
        try:
            import yaml

            value = yaml.safe_load(text)
        except Exception:
            value = text
        node, dot, name = key.partition(".")
        targets = [node] if dot else nodes
        for n in targets:
            if n not in out:
                raise SystemExit(f"-p {item!r}: node {n!r} is not launched")
            out[n][name if dot else key] = value
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("nodes", nargs="*", help=f"nodes (default all): {' '.join(NODE_NAMES)}")
    p.add_argument("--compose", action="store_true", help="all nodes in one process on one executor")
    p.add_argument("--params-dir", default=None, help="folder of <node>.yaml (default config/nodes)")
    p.add_argument("--network", action="store_true", help="discovery on the LAN (SUBNET) unless "
                   "ROS_AUTOMATIC_DISCOVERY_RANGE is set; default LOCALHOST")
    p.add_argument("-p", "--param", action="append", default=[], help="[node.]name=value override")
    opts = p.parse_args(argv)
    configure_ros_environment(network=opts.network)  # says so once; every node process inherits it
    nodes = opts.nodes or list(NODE_NAMES)
    unknown = [n for n in nodes if n not in NODE_NAMES]
    if unknown:
        p.error(f"unknown nodes {unknown}; choose from {list(NODE_NAMES)}")
    stop = threading.Event()
    received = []

    def handler(signum, frame):
        received.append(signum)
        stop.set()

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    suite = launch(nodes, _parse_params(opts.param, nodes), compose=opts.compose, params_dir=opts.params_dir)
    try:
        while not stop.is_set():
            if all(code is not None for code in suite.poll().values()):
                break  # every node ended by itself
            stop.wait(0.2)
    finally:
        codes = suite.shutdown()
        for s, h in old.items():
            signal.signal(s, h)
    bad = {n: c for n, c in codes.items() if c != 0}
    for n, c in bad.items():
        print(f"launch_suite: {n} exited with {c}", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
