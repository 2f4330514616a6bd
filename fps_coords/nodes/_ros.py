"""Shared rclpy plumbing of the fps_coords nodes: parameters with validation, problems
reported once (log) and as /diagnostics, and the Jazzy-safe ``main``."""

import contextlib
import faulthandler
import math
import os
import signal
import sys
import threading
import time

import numpy as np
import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from fps_msgs_py import MessageError, configure_ros_environment
from fps_msgs_py.env import wants_network
from fps_msgs_py.diagnostics import Level, diagnostic_array, diagnostic_status
from fps_msgs_py.stamps import stamp_to_ns
from fps_msgs_py.topics import DIAGNOSTICS

from . import NAMESPACE


def finite(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def positive(v):
    return finite(v) and v > 0


def non_negative(v):
    return finite(v) and v >= 0


def site_ok(v):
    """True for a site name config/sites.yaml knows ("APO", "LCO")."""
    from ..errors import FPSError
    from ..sites import get_site

    try:
        get_site(v)
        return True
    except FPSError:
        return False


class FPSNode(Node):
    """A node with validated parameters and once-per-problem reporting.

    ``declare(name, default, check, description)``: ``check(value) -> bool`` is run by the
    on-set callback, which vetoes a bad value with a reason naming the parameter and the value.
    ``problem(key, message)`` logs each episode of problem ``key`` once, when it starts (its first
    report, or the first after ``resolve(key)`` cleared it: :class:`.logic.ProblemEpisodes`), and
    publishes a /diagnostics status every time. Nodes call ``resolve(key)`` where they next do that
    work without the problem, so a problem that comes back is logged again.
    """

    def destroy_node(self):
        """rclpy's teardown of this node, bounded by :data:`TEARDOWN_LIMIT_S` (see
        :func:`bound_middleware_teardown`). A subclass does its own closing (e.g. the recorder's
        file) before calling this, so that work is never cut short."""
        bound_middleware_teardown(self.get_name())  # armed only inside node_teardown()
        super().destroy_node()

    def __init__(self, name, **kwargs):
        kwargs.setdefault("namespace", NAMESPACE)  # /fps/<name>: see fps_coords.nodes.NAMESPACE
        super().__init__(name, **kwargs)
        self._checks = {}
        self._descriptions = {}
        from .logic import ProblemEpisodes

        self._episodes = ProblemEpisodes()
        self.diagnostics_pub = self.create_publisher(DIAGNOSTICS.msg_type, DIAGNOSTICS.name,
                                                     DIAGNOSTICS.publisher_qos)
        self.add_on_set_parameters_callback(self._on_set)

    def declare(self, name, default, check=None, description="", read_only=False):
        """``read_only``: fixed at start-up (``site``, ``metrology``: what the node loaded); a change at
        run time is refused by rclpy with a reason."""
        self._checks[name] = check
        self._descriptions[name] = description
        value = self.declare_parameter(name, default, ParameterDescriptor(description=description,
                                                                          read_only=read_only)).value
        if check is not None and not check(value):
            raise ValueError(f"{self.get_name()}: parameter {name}={value!r} is invalid ({description})")
        return value

    def declare_instrument(self):
        """Declare the read-only ``site`` and ``metrology`` parameters and load that Instrument.

        ``metrology`` '' means the site's shipped folder; metrology of another site is refused
        (CalibrationError at start-up)."""
        from ..instrument import Instrument

        site = self.declare("site", "APO", site_ok, "site name", read_only=True)
        metrology = self.declare("metrology", "", lambda v: isinstance(v, str),
                                 "metrology folder ('' = the site's shipped one)", read_only=True)
        return Instrument(site, metrology=metrology or None)

    def declare_freshness(self, watched=()):
        """Contract v2 freshness: ``max_input_age_s`` (node clock; an input older than this is not
        acted on; 0 = off) and ``watchdog_s`` (a WARN diagnostic when one of the ``watched`` inputs
        has not come for this long; 0 = off). The watchdog counts **wall** seconds (a steady clock):
        on sim time the clock stands still in lockstep and jumps between fields, which would hide a
        dead input or fake one. A clock that jumps backwards calls :meth:`on_clock_reset`
        (override it to reset ordering state)."""
        from rclpy.clock import Clock, ClockType, JumpThreshold
        from rclpy.duration import Duration

        from .logic import InputGate, Watchdog

        self.declare("max_input_age_s", 0.0, non_negative, "oldest input acted on, s of node clock (0 = off)")
        self.declare("watchdog_s", 0.0, non_negative, "warn when an expected input stops for this long, s (0 = off)")
        self.watchdogs = {w: Watchdog(w, self.param("watchdog_s")) for w in watched}
        self.age_gate = InputGate("input", self.param("max_input_age_s"), strict=False)
        if self.watchdogs:
            self.create_timer(1.0, self._check_watchdogs, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._jump = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1), on_clock_change=True),
            post_callback=self._on_jump)

    def feed(self, what):
        w = getattr(self, "watchdogs", {}).get(what)
        if w is not None:
            w.feed(time.monotonic_ns())
            self.resolve(f"watchdog_{what.replace(' ', '_')}")

    def _check_watchdogs(self):
        now = time.monotonic_ns()
        for what, w in self.watchdogs.items():
            w.timeout_s = self.param("watchdog_s")
            msg = w.check(now)
            if msg is not None:
                self.problem(f"watchdog_{what.replace(' ', '_')}", msg)

    def _on_jump(self, jump):
        from rclpy.clock import ClockChange

        if jump.delta.nanoseconds < 0 or jump.clock_change in (ClockChange.ROS_TIME_ACTIVATED,
                                                               ClockChange.ROS_TIME_DEACTIVATED):
            self.get_logger().info(f"clock jumped by {jump.delta.nanoseconds / 1e9:.3f} s: ordering state reset")
            self.on_clock_reset()

    def too_old(self, what, t):
        """True (and reported) when input ``what`` stamped ``t`` is older than ``max_input_age_s``."""
        self.age_gate.max_age_s = self.param("max_input_age_s")
        bad = self.age_gate.refuse(t, self.now_ns())
        key = f"old_{what.replace(' ', '_')}"
        if bad is not None:
            self.problem(key, f"ignored {what}{bad[1][len('ignored input'):]}")
            return True
        self.resolve(key)
        return False

    def on_clock_reset(self):
        """Called when the node clock jumps backwards or changes source; nodes reset their order here."""

    def param(self, name):
        return self.get_parameter(name).value

    def _on_set(self, params):
        for p in params:
            check = self._checks.get(p.name)
            if check is not None and not check(p.value):
                return SetParametersResult(successful=False,
                                           reason=f"{p.name}={p.value!r} is invalid ({self._descriptions.get(p.name)})")
        return SetParametersResult(successful=True)

    def now_ns(self):
        return self.get_clock().now().nanoseconds

    def problem(self, key, message, level=Level.WARN, values=None, stamp_ns=None):
        if self._episodes.start(key):
            (self.get_logger().error if level == Level.ERROR else self.get_logger().warning)(message)
        self.publish_status(diagnostic_status(level, f"{self.get_name()}: {key}", message, values), stamp_ns)

    def resolve(self, key):
        """Problem ``key`` is cleared: its next report starts a new episode and is logged again."""
        self._episodes.clear(key)

    def decode(self, topic, msg, key, what, check=None):
        """``topic.from_msg(msg)`` (then ``check(rows)``, which may raise) or None when the message
        is malformed: reported as problem ``key`` ("ignored <what>: <reason>") and the node keeps
        its last good state. A good message clears the problem so the next bad one is logged again."""
        from ..errors import FPSError

        try:
            rows = topic.from_msg(msg)
            if check is not None:
                check(rows)
        except (MessageError, FPSError) as exc:
            self.problem(key, f"ignored {what}: {exc}")
            return None
        self.resolve(key)
        return rows

    def on_field_id(self, msg):
        """DESIGN_FIELD callback of nodes that only need the current field id."""
        from fps_msgs_py.topics import DESIGN_FIELD

        rows = self.decode(DESIGN_FIELD, msg, "bad_field", "design field")
        if rows is not None:
            self.field_id = int(rows[0]["field_id"])

    def on_guide_stars(self, msg):
        """DESIGN_GUIDE_STARS callback: keeps the design's guide stars as columns in ``self.stars``."""
        from fps_msgs_py.topics import DESIGN_GUIDE_STARS

        def one_design(rows):
            if len(np.unique(rows["design_id"])) > 1:
                raise MessageError(f"rows of designs {np.unique(rows['design_id']).tolist()}")

        # the check inside decode: the problem clears only on guide stars that are good in full
        rows = self.decode(DESIGN_GUIDE_STARS, msg, "bad_guide_stars", "guide stars", one_design)
        if rows is None:
            return
        designs = np.unique(rows["design_id"])
        self.stars = {n: rows[n] for n in rows.dtype.names}
        by = getattr(self, "guide_stars", None)
        if by is None:
            by = self.guide_stars = {}
        d = int(designs[0]) if len(designs) else -1
        by.pop(d, None)
        by[d] = self.stars
        while len(by) > 4:
            by.pop(next(iter(by)))

    def stars_of(self, design_id):
        """Guide stars of design ``design_id`` (None if they have not arrived): joined by identity."""
        return getattr(self, "guide_stars", {}).get(int(design_id))

    def publish_status(self, status, stamp_ns=None):
        stamp = self.now_ns() if stamp_ns is None else stamp_ns
        self.diagnostics_pub.publish(diagnostic_array([status], max(int(stamp), 0)))


def header_ns(msg):
    return stamp_to_ns(msg.header.stamp)


SLOW_TEARDOWN_S = 3.0  # destroy_node + try_shutdown longer than this dumps the stacks
STACK_DUMP_SIGNAL = signal.SIGUSR1


TEARDOWN_LIMIT_S = 4.0  # rcl/DDS teardown longer than this: the process exits without it
_teardown = {"bounded": False, "armed": False, "done": threading.Event(), "timers": []}


class _LibcExitTimer:
    """A deadline that ends the process with ``_exit(0)`` from a thread glibc starts itself
    (``timer_create`` with ``SIGEV_THREAD``), after writing ``message`` to stderr (``perror``,
    so the line ends ``: Success``). No Python runs in that thread: it fires even while the main
    thread holds the GIL inside a C extension, which a Python watchdog thread cannot (seen in CI:
    the camera node stuck in rclpy's ``destroy_node`` with the GIL held, its Python watchdog
    never woke, the launcher SIGKILLed it at 8 s). ``available()`` is False where libc has no
    ``timer_create`` (not glibc >= 2.34 / Linux): the caller then uses a Python thread."""

    CLOCK_MONOTONIC = 1
    SIGEV_THREAD = 2

    def __init__(self):
        import ctypes
        import ctypes.util

        self._c = ctypes
        try:
            self._libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            self._libc.timer_create
            self._libc.timer_settime
        except (OSError, AttributeError):
            self._libc = None
        self._keep = []  # C strings the timer threads read: alive as long as the timers
        self._timers = []

    def available(self):
        return self._libc is not None

    def _timer(self, after_s, function, value):
        c = self._c

        class SigEvent(c.Structure):  # struct sigevent, Linux 64-bit layout (64 bytes)
            _fields_ = [("value", c.c_void_p), ("signo", c.c_int), ("notify", c.c_int),
                        ("function", c.c_void_p), ("attributes", c.c_void_p), ("pad", c.c_int * 8)]

        class TimeSpec(c.Structure):
            _fields_ = [("sec", c.c_long), ("nsec", c.c_long)]

        class ITimerSpec(c.Structure):
            _fields_ = [("interval", TimeSpec), ("value", TimeSpec)]

        ev = SigEvent(value=value, notify=self.SIGEV_THREAD, function=c.cast(function, c.c_void_p).value)
        tid = c.c_void_p()
        if self._libc.timer_create(self.CLOCK_MONOTONIC, c.byref(ev), c.byref(tid)) != 0:
            raise OSError(c.get_errno(), "timer_create failed")
        self._timers.append(tid)
        sec = int(after_s)
        spec = ITimerSpec(value=TimeSpec(sec, int(round((after_s - sec) * 1e9))))
        if self._libc.timer_settime(tid, 0, c.byref(spec), None) != 0:
            raise OSError(c.get_errno(), "timer_settime failed")

    def arm(self, after_s, message):
        """``message`` on stderr at ``after_s`` s, ``_exit(0)`` 0.1 s later."""
        text = self._c.create_string_buffer(message.encode("utf-8", "replace"))
        self._keep.append(text)
        self._timer(after_s, self._libc.perror, self._c.addressof(text))
        self._timer(after_s + 0.1, self._libc._exit, None)

    def cancel(self):
        for tid in self._timers:
            self._libc.timer_delete(tid)
        self._timers.clear()


def bound_middleware_teardown(name, limit_s=None):
    """Arm, once per process and only inside :func:`node_teardown`, a deadline over the rest of
    the process's ROS teardown (destroy_node, try_shutdown). Seen in CI runs: a node whose work
    was done (every message recorded) stuck for > 8 s in rclpy's ``destroy_node`` inside rcl's
    node fini, holding the GIL, until the launcher SIGKILLed it. Past ``limit_s`` the node says
    so on stderr (the stacks were dumped at :data:`SLOW_TEARDOWN_S`) and exits 0 without the
    rest of the teardown: its outputs are complete, and Ctrl-C always ends in bounded time. The
    deadline is a libc timer (:class:`_LibcExitTimer`), which needs no GIL; a Python thread only
    where libc has none."""
    if not _teardown["bounded"] or _teardown["armed"]:
        return
    _teardown["armed"] = True
    limit_s = TEARDOWN_LIMIT_S if limit_s is None else limit_s
    message = (f"{name}: ROS middleware teardown did not finish in {limit_s:g} s (stacks above): "
               f"exiting without it")
    sys.stdout.flush()
    sys.stderr.flush()
    timer = _LibcExitTimer()
    if timer.available():
        try:
            timer.arm(limit_s, message)
            _teardown["timers"].append(timer)
            return
        except OSError:
            timer.cancel()
    done = _teardown["done"]

    def watch():
        if not done.wait(limit_s):
            try:
                print(message, file=sys.stderr, flush=True)
            finally:
                os._exit(0)

    threading.Thread(target=watch, name="teardown-watchdog", daemon=True).start()


def enable_stack_dumps():
    """SIGUSR1 writes every thread's Python stack to stderr (a night's ``nodes.log``). The
    launcher sends it to a process that is still running before it SIGKILLs it, so a node that
    would not stop says where it was stuck."""
    faulthandler.register(STACK_DUMP_SIGNAL, all_threads=True)


@contextlib.contextmanager
def node_teardown():
    """The teardown of a node process (``run``, fps-compose): every thread's stack is dumped if it
    takes longer than :data:`SLOW_TEARDOWN_S` (it is ~0.1 s when all is well), and the ROS
    middleware part of it (:meth:`FPSNode.destroy_node` onwards) is bounded by
    :func:`bound_middleware_teardown`. Outside this block (a test's own process, a node made in
    a script) nothing is armed."""
    _teardown.update(bounded=True, armed=False)
    _teardown["done"].clear()
    faulthandler.dump_traceback_later(SLOW_TEARDOWN_S, exit=False)
    try:
        yield
    finally:
        _teardown["done"].set()
        while _teardown["timers"]:
            _teardown["timers"].pop().cancel()
        _teardown["bounded"] = False
        faulthandler.cancel_dump_traceback_later()


def run(node_class, args=None):
    """The Jazzy-safe main: init, spin, quiet on Ctrl-C / SIGTERM / shutdown races, always clean up."""
    args = sys.argv if args is None else args
    configure_ros_environment(network=wants_network(args))  # says which discovery range is in force
    rclpy.init(args=args)
    enable_stack_dumps()
    node = None
    try:
        node = node_class()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
    finally:
        with node_teardown():
            if node is not None:
                try:
                    node.destroy_node()
                except Exception:  # noqa: BLE001 - the same shutdown race, met while tearing down
                    if rclpy.ok():
                        raise
            rclpy.try_shutdown()
