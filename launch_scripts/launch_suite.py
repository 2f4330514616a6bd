"""Start a chosen set of fps_coords nodes, as separate processes or composed in one.

    python launch_scripts/launch_suite.py design pointing field robot guider camera
    python launch_scripts/launch_suite.py --compose            # all nodes, one process, one executor
    python launch_scripts/launch_suite.py pointing -p pointing.rate_hz=10 -p use_sim_time=true
    python launch_scripts/launch_suite.py --respawn guider,camera --respawn-delay 2

Each node process is ``<python> -m fps_coords.nodes.<name> --ros-args --params-file
config/nodes/<name>.yaml -p k:=v ...`` started in its own session; the environment is
``os.environ`` plus the project's ROS defaults (LOCALHOST discovery, Fast DDS profile) where the
user has not set them. SIGINT/SIGTERM are forwarded as SIGINT; a process still running after
``term_after`` s gets SIGTERM, after ``kill_after`` s more SIGUSR1 (every node dumps its Python
stacks to stderr) and SIGKILL.

``-p [node.]name=value`` overrides are typed by the parameter's declared type (the default of
its ``declare(...)`` in the node's module, else its type in ``<params-dir>/<node>.yaml``): an
integer given for a double is passed as a double, text for a string parameter stays text, and a
value that cannot be the declared type is refused before anything starts (exit 2).

Like ``ros2 launch``, the launcher watches its processes: a node that exits by itself (not
stopped or restarted by the launcher) is reported at once on stderr with its exit code; a node
named in ``--respawn`` is started again after ``--respawn-delay`` s, any other one shuts the whole
suite down and the launcher exits 1. Exit code 0 when the suite was stopped by SIGINT/SIGTERM
and every node exited 0.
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


#: Parameters rclpy declares on every node itself (name -> type).
ROS_BUILTIN_PARAMETERS = {"use_sim_time": "bool", "start_type_description_service": "bool"}


def parameter_type(value):
    """ROS parameter type name of a Python value ("bool", "integer", "double", "string",
    "<element>_array"), or None when it has none (None, an empty or mixed list, a dict)."""
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, str):
        return "string"
    if isinstance(value, (list, tuple)) and value:
        kinds = {parameter_type(v) for v in value}
        if kinds == {"integer", "double"}:
            return "double_array"
        if len(kinds) == 1 and next(iter(kinds)) in ("bool", "integer", "double", "string"):
            return next(iter(kinds)) + "_array"
    return None


def _function_locals(fn, namespace):
    """The simple local names of function ``fn`` (``D = ROBOT_DEFAULTS``, ``from .x import Y``),
    evaluated in order in ``namespace`` (a module's globals); statements that fail are skipped."""
    import ast

    local = {}
    for stmt in fn.body:
        simple = isinstance(stmt, (ast.Import, ast.ImportFrom)) or (
            isinstance(stmt, ast.Assign) and len(stmt.targets) == 1 and isinstance(stmt.targets[0], ast.Name))
        if simple:
            try:
                exec(compile(ast.Module([stmt], []), "<declare>", "exec"), dict(namespace), local)  # noqa: S102
            except Exception:  # noqa: BLE001 - a name computed from something else: not needed
                pass
    return local


def _source_declarations(tree, namespace=None):
    """{name: type} of every ``.declare("name", default, ...)`` and ``.declare_parameter("name",
    default, ...)`` call in an ``ast`` tree: a literal default, or one computed from the names of
    ``namespace`` (the module's globals) and its function's simple locals (``D["park_alpha"]``).
    A default that cannot be evaluated here (the site's altitude limit) is left out."""
    import ast

    out = {}
    functions = [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))] or [tree]
    for fn in functions:
        local = None
        for call in ast.walk(fn):
            if not (isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute)
                    and call.func.attr in ("declare", "declare_parameter")):
                continue
            args = list(call.args) + [k.value for k in call.keywords if k.arg in ("default", "value")]
            if len(args) < 2 or not (isinstance(args[0], ast.Constant) and isinstance(args[0].value, str)):
                continue
            try:
                value = ast.literal_eval(args[1])
            except ValueError:
                if namespace is None:
                    continue
                if local is None:
                    local = _function_locals(fn, namespace) if fn is not tree else {}
                try:
                    value = eval(compile(ast.Expression(args[1]), "<declare>", "eval"), dict(namespace), local)  # noqa: S307
                except Exception:  # noqa: BLE001 - computed from the node's state: the YAML's type
                    continue
            kind = parameter_type(value)
            if kind is not None:
                out.setdefault(args[0].value, kind)
    return out


def declared_parameters(name, params_dir=None):
    """{parameter: declared type} of node ``name``: rclpy's own parameters, the defaults of the
    ``declare`` calls in ``fps_coords/nodes/<name>.py`` (literal, or computed from module-level
    names such as ``ROBOT_DEFAULTS``: the module is imported, no node is created) and the shared
    ones of ``fps_coords/nodes/_ros.py`` (rclpy types a parameter by its declared default), then
    for a default computed at run time, the type of its value in ``<params_dir>/<name>.yaml``.
    tests/test_launch_behaviour.py checks the result against every real node."""
    import importlib.util

    import ast

    out = dict(ROS_BUILTIN_PARAMETERS)
    module = importlib.import_module(f"fps_coords.nodes.{name}")
    with open(module.__file__, encoding="utf-8") as fh:
        text = fh.read()
    out.update((k, v) for k, v in _source_declarations(ast.parse(text), vars(module)).items() if k not in out)
    shared = importlib.util.find_spec("fps_coords.nodes._ros").origin
    with open(shared, encoding="utf-8") as fh:
        tree = ast.parse(fh.read())
    for fn in ast.walk(tree):  # FPSNode.declare_instrument(), declare_freshness(): when the node calls them
        if isinstance(fn, ast.FunctionDef) and fn.name.startswith("declare_") and f".{fn.name}(" in text:
            out.update((k, v) for k, v in _source_declarations(fn).items() if k not in out)
    path = os.path.join(default_params_dir() if params_dir is None else params_dir, f"{name}.yaml")
    if os.path.exists(path):
        import yaml

        with open(path, encoding="utf-8") as fh:
            doc = yaml.safe_load(fh) or {}
        for section in doc.values():
            for k, v in ((section or {}).get("ros__parameters") or {}).items():
                kind = parameter_type(v)
                if kind is not None:
                    out.setdefault(k, kind)
    return out


class ParameterTypeError(ValueError):
    """An override that cannot be given the parameter's declared type."""


def coerce_parameter(node, key, value, text, kind):
    """``value`` (parsed from ``text``) as declared type ``kind`` (None: unknown, left as parsed)."""
    if kind is None:
        return value
    if kind == "string":
        return value if isinstance(value, str) else text.strip()
    if kind.endswith("_array"):
        if not isinstance(value, (list, tuple)):
            raise ParameterTypeError(f"-p {node}.{key}={text}: {key} is a {kind.replace('_', ' ')}; give a "
                                     f"list, e.g. [{text}]")
        return [coerce_parameter(node, key, v, str(v), kind[:-len("_array")]) for v in value]
    if kind == "double" and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if (kind == "integer" and isinstance(value, int) and not isinstance(value, bool)) or \
            (kind == "bool" and isinstance(value, bool)):
        return value
    raise ParameterTypeError(f"-p {node}.{key}={text}: {key} is declared as {kind}, "
                             f"{text.strip()!r} is not one")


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


class NodeExit:
    """An exit of a node process the suite did not ask for: ``name``, ``code`` (negative: killed by
    that signal), ``respawn_at`` (monotonic s; None when the node is not respawned)."""

    def __init__(self, name, code, respawn_at=None):
        self.name, self.code, self.respawn_at = name, code, respawn_at

    def describe(self):
        if self.code is not None and self.code < 0:
            try:
                how = f"was killed by {signal.Signals(-self.code).name} (exit code {self.code})"
            except ValueError:
                how = f"was killed by signal {-self.code} (exit code {self.code})"
        else:
            how = f"exited with code {self.code}"
        return f"node {self.name} {how}"

    def __repr__(self):
        return f"NodeExit({self.name!r}, {self.code!r}, respawn_at={self.respawn_at!r})"


class Suite:
    """Running node processes: ``processes`` {name: Popen}; :meth:`restart`, :meth:`shutdown`.

    Supervision is opt-in (the launcher's ``main`` does it; a test or ``night.py`` that kills and
    starts nodes itself does not): :meth:`check` notices processes that exited without
    :meth:`stop` / :meth:`restart` / :meth:`shutdown` asking, starts again those named in
    ``respawn`` once ``respawn_delay`` s have passed, and returns the other ones; :meth:`supervise`
    calls it until one of those or a stop event. A process the suite stops on purpose is never an
    unexpected exit, even while :meth:`check` runs in another thread."""

    def __init__(self, commands, env=None, stdout=None, stderr=None, term_after=5.0, kill_after=3.0,
                 respawn=(), respawn_delay=1.0, respawn_max=None):
        self.commands = dict(commands)
        self.env = child_environment(env)
        self.stdout, self.stderr = stdout, stderr
        self.term_after, self.kill_after = term_after, kill_after
        unknown = [n for n in respawn if n not in self.commands]
        if unknown:
            raise ValueError(f"respawn {unknown}: not in this suite ({list(self.commands)})")
        if respawn_delay < 0:
            raise ValueError(f"respawn_delay {respawn_delay!r} must be >= 0")
        self.respawn, self.respawn_delay, self.respawn_max = set(respawn), float(respawn_delay), respawn_max
        self.processes = {}
        self.returncodes = {}
        self.exits = []  # every NodeExit seen by check(), in order
        self.respawns = {n: 0 for n in self.commands}  # times each node was respawned
        self._lock = threading.RLock()
        self._stopped = set()  # names stopped on purpose (until started again)
        self._pending = {}  # name -> NodeExit waiting for its respawn time
        for name in self.commands:
            self.start(name)

    def start(self, name):
        with self._lock:
            self._pending.pop(name, None)
            self.processes[name] = subprocess.Popen(self.commands[name], env=self.env, start_new_session=True,
                                                    stdout=self.stdout, stderr=self.stderr)
            self._stopped.discard(name)
            return self.processes[name]

    def stop(self, name, sig=signal.SIGINT):
        """Stop one process (SIGINT, then SIGTERM, then SIGKILL); returns its exit code."""
        return self._stop({name: self.processes[name]}, sig)[name]

    def restart(self, name):
        with self._lock:
            code = self.stop(name)
            self.start(name)
        return code

    def poll(self):
        return {n: p.poll() for n, p in self.processes.items()}

    def check(self, now=None):
        """One supervision step; returns the new :class:`NodeExit` of nodes that are not respawned
        (also appended, with the respawned ones, to :attr:`exits`)."""
        now = time.monotonic() if now is None else now
        fatal = []
        with self._lock:
            for name, p in list(self.processes.items()):
                if name in self._stopped or name in self._pending:
                    continue
                code = p.poll()
                if code is None:
                    continue
                self.returncodes[name] = code
                again = name in self.respawn and (self.respawn_max is None or self.respawns[name] < self.respawn_max)
                ev = NodeExit(name, code, now + self.respawn_delay if again else None)
                self.exits.append(ev)
                if again:
                    self._pending[name] = ev
                else:
                    self._stopped.add(name)  # reported once
                    fatal.append(ev)
            for name, ev in list(self._pending.items()):
                if now >= ev.respawn_at:
                    self.respawns[name] += 1
                    self.start(name)
        return fatal

    def supervise(self, stop=None, period=0.1, report=None):
        """:meth:`check` every ``period`` s until a node exits unexpectedly and is not respawned
        (returns its :class:`NodeExit`), or ``stop`` (a threading.Event) is set (returns None).
        ``report(text)`` is told of every unexpected exit and respawn at once."""
        stop = stop or threading.Event()
        seen = len(self.exits)
        while True:
            respawned = dict(self.respawns)
            fatal = self.check()
            if report is not None:
                for ev in self.exits[seen:]:
                    then = (f"; respawning in {self.respawn_delay:g} s" if ev.respawn_at is not None
                            else "; shutting the suite down")
                    report(ev.describe() + then)
                for name, k in self.respawns.items():
                    if k != respawned[name]:
                        report(f"node {name} respawned (#{k}, pid {self.processes[name].pid})")
            seen = len(self.exits)
            if fatal:
                return fatal[0]
            if stop.wait(period):
                return None

    def _stop(self, procs, sig):
        with self._lock:
            self._stopped.update(procs)
            for n in procs:
                self._pending.pop(n, None)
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
            if nxt == signal.SIGKILL:
                self._before_kill({n: p for n, p in procs.items() if p.poll() is None})
            for p in alive:
                try:
                    os.killpg(p.pid, nxt)  # its own session: take any children with it
                except ProcessLookupError:
                    pass
        codes = {n: p.wait(timeout=5.0) for n, p in procs.items()}
        self.returncodes.update(codes)
        return codes

    def _before_kill(self, alive):
        """Say which processes did not stop after SIGINT and SIGTERM, and ask each for its Python
        stacks (SIGUSR1: fps_coords.nodes._ros.enable_stack_dumps) before the SIGKILL, so the node
        log shows where it was stuck."""
        out = self.stderr if hasattr(self.stderr, "write") else sys.stderr
        grace = self.term_after + self.kill_after
        try:
            print(f"launcher: {', '.join(alive)} still running {grace:g} s after the stop signal: "
                  f"stacks requested (SIGUSR1), then SIGKILL", file=out, flush=True)
        except (OSError, ValueError):
            pass
        for p in alive.values():
            try:
                p.send_signal(signal.SIGUSR1)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + 0.5  # faulthandler writes at once; give the pipe a moment
        while time.monotonic() < deadline and any(p.poll() is None for p in alive.values()):
            time.sleep(0.02)

    def shutdown(self, sig=signal.SIGINT):
        """Stop every process; returns {name: exit code}."""
        with self._lock:
            procs = dict(self.processes)
        return self._stop(procs, sig)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.shutdown()


def launch(nodes=NODE_NAMES, params=None, *, compose=False, params_dir=None, env=None, stdout=None, stderr=None,
           python=None, respawn=(), respawn_delay=1.0, respawn_max=None):
    """Start ``nodes`` (names from fps_coords.nodes.NODE_NAMES); ``params`` {node: {param: value}}
    overrides the YAML in ``params_dir`` (default config/nodes). ``compose=True``: one process,
    one SingleThreadedExecutor, named ``"compose"``. ``respawn`` (process names),
    ``respawn_delay`` and ``respawn_max`` are the :class:`Suite`'s. Returns a :class:`Suite`."""
    nodes = list(nodes)
    for n in nodes:
        if n not in NODE_NAMES:
            raise ValueError(f"unknown node {n!r}; choose from {list(NODE_NAMES)}")
    params = params or {}
    if compose:
        commands = {"compose": compose_command(nodes, {n: params.get(n, {}) for n in nodes}, params_dir, python)}
    else:
        commands = {n: node_command(n, params.get(n), params_dir, python) for n in nodes}
    return Suite(commands, env=env, stdout=stdout, stderr=stderr, respawn=respawn, respawn_delay=respawn_delay,
                 respawn_max=respawn_max)


def _parse_params(items, nodes, params_dir=None, warn=None):
    """``-p [node.]name=value`` items -> {node: {name: value}}, each value parsed as YAML and given
    its parameter's declared type (:func:`declared_parameters`); SystemExit naming a bad item.
    ``warn(text)`` is told of a parameter the node does not declare (the node would ignore it)."""
    import yaml

    out = {n: {} for n in nodes}
    declared = {}
    for item in items:
        key, _, text = item.partition("=")
        if not _:
            raise SystemExit(f"-p {item!r}: expected [node.]name=value")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            value = text
        node, dot, name = key.partition(".")
        targets = [node] if dot else nodes
        name = name if dot else key
        for n in targets:
            if n not in out:
                raise SystemExit(f"-p {item!r}: node {n!r} is not launched")
            if n not in declared:
                declared[n] = declared_parameters(n, params_dir)
            kind = declared[n].get(name)
            if kind is None and warn is not None:
                warn(f"-p {item}: node {n} declares no parameter {name!r}; it will ignore it "
                     f"(its parameters: {', '.join(sorted(declared[n]))})")
            try:
                out[n][name] = coerce_parameter(n, name, value, text, kind)
            except ParameterTypeError as exc:
                raise SystemExit(str(exc)) from None
    return out


def _names(items, choices):
    out = []
    for item in items:
        for name in filter(None, (s.strip() for s in item.split(","))):
            if name == "all":
                out.extend(choices)
            elif name not in choices:
                raise SystemExit(f"--respawn {name!r}: not a launched process (launched: {', '.join(choices)})")
            else:
                out.append(name)
    return list(dict.fromkeys(out))


def main(argv=None):
    p = argparse.ArgumentParser(prog="fps-launch", description=__doc__.splitlines()[0],
                                epilog="A node that exits by itself shuts the suite down (exit 1), unless it is "
                                       "named in --respawn.")
    p.add_argument("nodes", nargs="*", help=f"nodes (default all): {' '.join(NODE_NAMES)}")
    p.add_argument("--compose", action="store_true", help="all nodes in one process on one executor")
    p.add_argument("--params-dir", default=None, help="folder of <node>.yaml (default config/nodes)")
    p.add_argument("--network", action="store_true", help="discovery on the LAN (SUBNET) unless "
                   "ROS_AUTOMATIC_DISCOVERY_RANGE is set; default LOCALHOST")
    p.add_argument("-p", "--param", action="append", default=[],
                   help="[node.]name=value override, typed by the parameter's declared type")
    p.add_argument("--respawn", action="append", default=[], metavar="NODE[,NODE]",
                   help="start these nodes again when they exit ('all': every node; with --compose: 'compose')")
    p.add_argument("--respawn-delay", type=float, default=1.0, metavar="S", help="s before a respawn (default 1)")
    p.add_argument("--respawn-max", type=int, default=None, metavar="N",
                   help="respawn a node at most N times, then shut down (default: no limit)")
    opts = p.parse_args(argv)
    configure_ros_environment(network=opts.network)  # says so once; every node process inherits it
    nodes = opts.nodes or list(NODE_NAMES)
    unknown = [n for n in nodes if n not in NODE_NAMES]
    if unknown:
        p.error(f"unknown nodes {unknown}; choose from {list(NODE_NAMES)}")
    if opts.respawn_delay < 0:
        p.error("--respawn-delay must be >= 0")

    def say(text):
        print(f"fps-launch: {text}", file=sys.stderr, flush=True)

    try:
        params = _parse_params(opts.param, nodes, opts.params_dir, warn=lambda t: say(f"warning: {t}"))
        respawn = _names(opts.respawn, ["compose"] if opts.compose else nodes)
    except SystemExit as exc:
        p.error(str(exc))
    stop = threading.Event()

    def handler(signum, frame):
        stop.set()

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    suite = launch(nodes, params, compose=opts.compose, params_dir=opts.params_dir, respawn=respawn,
                   respawn_delay=opts.respawn_delay, respawn_max=opts.respawn_max)
    try:
        failed = suite.supervise(stop, report=say)
    finally:
        codes = suite.shutdown()
        for s, h in old.items():
            signal.signal(s, h)
    if failed is not None:
        codes[failed.name] = failed.code
    bad = {n: c for n, c in codes.items() if c != 0}
    for n, c in bad.items():
        say(f"{n} exited with {c}")
    return 1 if (bad or failed is not None) else 0


if __name__ == "__main__":
    sys.exit(main())
