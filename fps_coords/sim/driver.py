"""The night driver: an rclpy node (own Context) that owns ``/clock`` and runs a night plan's
slots through the suite on sim time.

* ``speed=None`` (``--speed max``): lockstep. The clock is set to each boresight tick of a field's
  window in turn and advanced only once that update's robot status (and commands) and guider scale
  -- stamped with the tick -- have arrived, so every update is complete and a rerun is identical.
  Between fields the clock jumps over the overhead.
  An update still incomplete after ``gap_s`` (a node died or is restarting) is recorded in
  :attr:`NightDriver.gaps` and the night goes on with the next tick; only when no update has
  completed for ``timeout`` s does the night fail. If the design node came back with another field
  (a restarted design node publishes its start-up design), the field's design is set again.
* ``speed=F``: the clock runs continuously at F x wall time (overheads included) and nodes that fall
  behind simply see fewer updates.

Robot moves (plan ``robots.moves``, issue 13): every field starts with the move from the fold
and ends by folding. The robot node publishes the move to the field's first configuration
(stamped with it); the driver then advances the clock by the move's duration (``advance``: a
boresight tick crossed by the jump is awaited as an update) until the positioners report the
robots arrived (/fps/sim/fibres stamped with the move's end). After the last update of a field
it calls the robot node's ``fold`` service and does the same with the fold. A window whose
start the moves overran starts at the first tick after the robots arrived.

FVC (plan ``fvc: {enabled}``, issue 14): after an unfold the simulated FVC images the robots at the move's
end and the FVC node answers (/fps/fvc/fit stamped with the image); when it asks for a
correction, the robot node publishes the correction move and the driver executes it like any
other move, and waits for the next image's answer -- until the FVC node is done or gives up.

A field change sets the design node's ``design_file`` parameter (the design node republishes
its design, latched; the pointing node follows the field message at once). Every message on the
summary topics is fed to a :class:`fps_coords.sim.summary.NightSummary` as it arrives.
"""

import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph_msgs.msg import Clock

from fps_msgs_py.stamps import ns_to_stamp, stamp_to_ns
from fps_msgs_py.topics import (BORESIGHT, CLOCK_TOPIC, DESIGN_FIELD, FVC_CORRECT, FVC_FIT, GUIDER_SCALE,
                                MOVE_CORRECTION, ROBOT_COMMANDS, ROBOT_MOVES, ROBOT_STATUS, SIM_FIBRES, SIM_TRUTH, TOPICS,
                                WOK_TARGETS)

from ..errors import FPSError
from ..nodes import NAMESPACE
from .plan import hhmm, iso
from .summary import NightSummary

N_SIM_NODES = 6  # design pointing field robot guider camera: each subscribes /clock (+ positioners with moves)
SETTLE_S = 1.0  # wall seconds between "every node is in the graph" and the first update
DRAIN_S = 0.5  # wall seconds the driver keeps spinning after the last update (see NightDriver.drain)
WARMUP_S = 1800.0  # first update this long before the first field (older than the guider's max_age)


class NightInterrupted(FPSError):
    """The night was stopped (Ctrl-C) before its end."""


class NightDriver:
    def __init__(self, plan, slots, *, speed=None, summary=None, stop=None, log=print, timeout=30.0,
                 gap_s=5.0):
        self.plan, self.slots, self.speed = plan, slots, speed
        self.gap_s = float(gap_s)
        self.gaps = []  # (tick ns, field id, what was missing) of updates given up after gap_s
        self.summary = summary if summary is not None else NightSummary()
        self.stop = stop
        self.log = log
        self.timeout = float(timeout)
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("night_driver", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.clock_pub = self.node.create_publisher(Clock, CLOCK_TOPIC.name, CLOCK_TOPIC.qos)
        self.truth_pub = self.node.create_publisher(SIM_TRUTH.msg_type, SIM_TRUTH.name, SIM_TRUTH.publisher_qos)
        self.params = AsyncParameterClient(self.node, f"/{NAMESPACE}/design")
        self.seen = {ROBOT_STATUS.name: set(), ROBOT_COMMANDS.name: set(), GUIDER_SCALE.name: set()}
        self.status_field = {}
        self.boresights = {}  # ms bucket -> {stamp: field id} of every boresight of a design
        self.design_field = None
        self.now_ns = 0
        self.moves_on = bool(getattr(getattr(plan, "robots", None), "moves", False))
        self.fvc_on = bool(getattr(getattr(plan, "fvc", None), "on", False))
        self.moves = {}  # trajectory stamp -> (kind (MoveKind), duration s, field id)
        self.fits = {}  # FVC image stamp -> action (FVCAction)
        self.arrivals = set()  # stamps of /fps/sim/fibres (start and end of each move)
        self.moved_design = None  # design the robots were last moved to (None: folded)
        self.late = {}  # field name -> s the window's start was overrun by the moves
        self.node.create_subscription(ROBOT_MOVES.msg_type, ROBOT_MOVES.name, self._on_moves, ROBOT_MOVES.queued_qos)
        self.node.create_subscription(FVC_FIT.msg_type, FVC_FIT.name, self._on_fit, FVC_FIT.publisher_qos)
        self.node.create_subscription(SIM_FIBRES.msg_type, SIM_FIBRES.name,
                                      lambda m: self.arrivals.add(stamp_to_ns(m.header.stamp)), SIM_FIBRES.publisher_qos)
        from std_srvs.srv import Trigger

        self.fold_client = self.node.create_client(Trigger, f"/{NAMESPACE}/robot/fold")
        for name in (BORESIGHT.name, WOK_TARGETS.name, ROBOT_STATUS.name, ROBOT_COMMANDS.name, GUIDER_SCALE.name):
            t = TOPICS[name]
            # as the recorder: the writers' history, so a late DDS match still sees the first updates
            self.node.create_subscription(t.msg_type, name, lambda m, n=name: self._on(n, m), t.publisher_qos)
        self.node.create_subscription(DESIGN_FIELD.msg_type, DESIGN_FIELD.name, self._on_field, DESIGN_FIELD.qos)

    # ------------------------------------------------------------------ plumbing
    def _on(self, name, msg):
        self.summary.add(name, time.time_ns(), time.time_ns(), msg)
        if name == BORESIGHT.name:
            row = BORESIGHT.from_msg(msg)[0]
            if int(row["design_id"]) >= 0:
                s = stamp_to_ns(msg.header.stamp)
                self.boresights.setdefault(s // 1_000_000, {})[s] = int(row["field_id"])
        if name in self.seen:
            t = stamp_to_ns(msg.header.stamp)
            self.seen[name].add(t)
            if name == ROBOT_STATUS.name:
                self.status_field.setdefault(t, self.summary.status[t][0])

    def _on_moves(self, msg):
        rows = ROBOT_MOVES.from_msg(msg)
        if len(rows):
            self.moves[stamp_to_ns(msg.header.stamp)] = (int(rows["unfold"][0]), float(rows["duration"][0]),
                                                         int(rows["field_id"][0]))

    def _on_fit(self, msg):
        rows = FVC_FIT.from_msg(msg)
        self.fits[stamp_to_ns(msg.header.stamp)] = int(rows["action"][0])

    def _on_field(self, msg):
        self.design_field = int(DESIGN_FIELD.from_msg(msg)[0]["field_id"])

    def _check_stop(self):
        if self.stop is not None and self.stop.is_set():
            raise NightInterrupted("stopped")

    def spin_until(self, predicate, timeout, what, republish=True):
        deadline = time.monotonic() + timeout
        last = 0.0
        while True:
            self._check_stop()
            if predicate():
                return True
            now = time.monotonic()
            if now > deadline:
                raise FPSError(f"night driver: timed out after {timeout:g} s waiting for {what}")
            if republish and now - last > 0.05 and self.now_ns > 0:  # /clock is best effort: repeat it
                self.clock_pub.publish(Clock(clock=ns_to_stamp(self.now_ns)))
                last = now
            self.executor.spin_once(timeout_sec=0.01)

    def wait(self, predicate, timeout, what, failed, republish=True):
        """:meth:`spin_until`, but a timeout logs ``failed`` and returns False instead of raising
        (a Ctrl-C still raises NightInterrupted)."""
        try:
            self.spin_until(predicate, timeout, what, republish=republish)
            return True
        except NightInterrupted:
            raise
        except FPSError:
            self.log(failed)
            return False

    def set_clock(self, t_ns):
        self.now_ns = int(t_ns)
        self.clock_pub.publish(Clock(clock=ns_to_stamp(self.now_ns)))
        # The truth goes into the log too, so plots and reviews can compare the guider against it.
        tr = self.plan.truth
        self.truth_pub.publish(SIM_TRUTH.to_msg(dict(
            scale=[float(tr.scale(self.now_ns))], rotation=[float(tr.rotation_deg)],
            offset_x=[float(tr.offset_mm[0])], offset_y=[float(tr.offset_mm[1])],
            temperature=[float(tr.weather.temperature(self.now_ns))]), self.now_ns))

    def set_design(self, path, attempt_s=5.0):
        """Give the design node ``path``. The request is sent again every ``attempt_s`` (up to the
        driver's timeout): to a design node just restarted, whose service the graph shows before DDS
        has matched its reply writer with us, the first answer can be lost -- a CI run waited 30 s
        for it with the clock stopped and the night failed. Setting the same file twice is harmless."""
        if not self.params.wait_for_services(timeout_sec=self.timeout):
            raise FPSError("night driver: the design node's parameter service is not available")
        deadline = time.monotonic() + self.timeout
        while True:
            fut = self.params.set_parameters([Parameter("design_file", value=str(path))])
            try:
                self.spin_until(fut.done, max(0.1, min(attempt_s, deadline - time.monotonic())),
                                "the design node to take the new design")
                break
            except NightInterrupted:
                raise
            except FPSError:
                if time.monotonic() >= deadline:
                    raise
                self.log(f"night: the design node did not answer within {attempt_s:g} s; asking again")
        res = fut.result().results[0]
        if not res.successful:
            raise FPSError(f"night driver: design node refused {path!r}: {res.reason}")

    def update_stamp(self, t, field_id):
        """The stamp of the update of clock tick ``t``: the last boresight of ``field_id`` stamped in
        [t, t + 1 ms) -- ``t`` itself, or 1 ns later when the pointing node published a field change at
        the clock reading of its last tick (one boresight per stamp). ``t`` if none came yet."""
        near = [s for s, f in self.boresights.get(t // 1_000_000, {}).items()
                if t <= s < t + 1_000_000 and f == field_id]
        return max(near) if near else t

    def complete(self, t, field_id, grace_s=1.0):
        """True when update ``t`` is complete: status of ``field_id`` and guider scale at the update's
        stamp (:meth:`update_stamp`), and the commands, unless they are ``grace_s`` late: a colliding
        configuration is never commanded."""
        t = self.update_stamp(t, field_id)
        if self.status_field.get(t) != field_id or t not in self.seen[GUIDER_SCALE.name]:
            return False
        if t in self.seen[ROBOT_COMMANDS.name]:
            return True
        self._grace = getattr(self, "_grace", {})
        first = self._grace.setdefault(t, time.monotonic())
        return time.monotonic() - first > grace_s

    # ------------------------------------------------------------------ the night
    def wait_ready(self):
        n = self.node
        need = N_SIM_NODES + (1 if self.moves_on else 0) + (2 if self.fvc_on else 0)
        self.spin_until(lambda: n.count_subscribers(CLOCK_TOPIC.name) >= need
                        and n.count_publishers(ROBOT_STATUS.name) >= 1 and n.count_publishers(GUIDER_SCALE.name) >= 1
                        and n.count_publishers(WOK_TARGETS.name) >= 1 and n.count_publishers(BORESIGHT.name) >= 1
                        and n.count_subscribers(BORESIGHT.name) >= 4 and self.design_field is not None
                        and self.params.services_are_ready()
                        and (not self.moves_on or self.fold_client.service_is_ready()),
                        max(self.timeout, 60.0), "every node of the suite to come up", republish=False)
        # The graph shows an endpoint before DDS has matched it with every peer (seconds under load):
        # give the matching a moment, or the first updates of the night can miss a reader.
        self.drain(SETTLE_S)

    def run(self, progress=None):
        """Run every slot; ``progress(slot, wall_s)`` is called after each one (skipped ones too)."""
        self.wait_ready()
        observed = [s for s in self.slots if not s.skipped]
        if not observed:
            for s in self.slots:
                progress and progress(s, 0.0)
            return self.summary
        if self.speed is None:
            self._run_lockstep(progress)
        else:
            self._run_paced(progress)
        self.drain()
        return self.summary

    def drain(self, seconds=DRAIN_S):
        """Keep spinning a moment after the last update, before anyone stops the suite: a reliable
        sample still in flight (a retransmission under load) reaches every reader, the recorder
        included, only while its writer exists (a CI run once lost the night's last wok table)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self._check_stop()
            self.executor.spin_once(timeout_sec=0.02)

    def _warmup(self, slot):
        p = self.plan.period_ns
        t = self.plan.align(slot.start_ns - int(WARMUP_S * 1e9))
        for attempt in range(5):
            self.set_clock(t)
            try:
                self.spin_until(lambda: self.complete(t, slot.field.field_id), 20.0, "the first update")
                return
            except FPSError:
                if attempt == 4:
                    raise
                t += p

    def _run_lockstep(self, progress):
        p = self.plan.period_ns
        first = True
        for s in self.slots:
            w0 = time.monotonic()
            if s.skipped:
                progress and progress(s, 0.0)
                continue
            fid = s.field.field_id
            if first:
                if self.design_field != fid:
                    self.set_design(s.design_file)
                self._warmup(s)
                self._maybe_move(self.now_ns, fid)
                first = False
            else:
                t = self.now_ns + 1_000_000  # 1 ms after the last tick: the slew update, before any timer tick
                self.set_clock(t)
                self.set_design(s.design_file)
                # The slew update lies outside the window. The field node may get this boresight before the
                # new design's field message and wait for the next one (the window's first tick) instead.
                if self.wait(lambda: self.complete(t, fid), 5.0, f"field {s.field.name} to reach the robots",
                             f"night: slew update of field {s.field.name} incomplete; continuing"):
                    self._maybe_move(t, fid)
            last_ok = time.monotonic()
            start = s.start_ns
            if self.now_ns >= start:  # the moves overran the window's start
                start = self.plan.align(self.now_ns + 1)
                self.late[s.field.name] = (start - s.start_ns) / 1e9
                self.log(f"night: field {s.field.name} starts {self.late[s.field.name]:.0f} s late: the robots "
                         f"arrived at {iso(self.now_ns)[11:19]}")
            for t in range(start, s.end_ns, p):
                self.set_clock(t)
                what = f"the update at {hhmm(t)} of field {s.field.name}"
                try:
                    self.spin_until(lambda: self.complete(t, fid), min(self.gap_s, self.timeout), what)
                    last_ok = time.monotonic()
                    self._maybe_move(t, fid)
                except NightInterrupted:
                    raise
                except FPSError:
                    if time.monotonic() - last_ok >= self.timeout:
                        raise FPSError(f"night driver: timed out after {self.timeout:g} s waiting for {what} "
                                       f"(no update complete since)") from None
                    self._gap(t, s)
            self._fold(fid)
            progress and progress(s, time.monotonic() - w0)

    # ------------------------------------------------------------------ robot moves
    def advance(self, t_ns, field_id):
        """Set the clock to ``t_ns``; a boresight tick the jump crosses fires the pointing node's
        timer once (an update stamped ``t_ns``), which is awaited like any update."""
        p = self.plan.period_ns
        before = self.now_ns
        self.set_clock(t_ns)
        if t_ns // p > before // p:
            self.wait(lambda: self.complete(t_ns, field_id), min(self.gap_s, self.timeout),
                      f"the update at {iso(t_ns)[11:19]} during a robot move",
                      f"night: the update at {iso(t_ns)[11:19]} during a robot move is incomplete; continuing")

    def _maybe_move(self, t, field_id):
        """After update ``t`` is complete: the first configuration of a design the robots were not
        moved to is where the robot node plans the move (published before the status): execute it."""
        if not self.moves_on:
            return
        ts = self.update_stamp(t, field_id)
        st = self.summary.status.get(ts)
        if st is None or st[0] != field_id or st[4] == self.moved_design:
            return
        self.moved_design = st[4]
        end = self._execute_move(ts, field_id, unfold=True, wait_s=10.0)
        if end is not None and self.fvc_on:
            self._fvc_loop(end, field_id)

    def _fvc_loop(self, image, field_id, wait_s=30.0):
        """After a move that ended at ``image`` (ns): wait for the FVC's answer to its image; while
        it asks for a correction, execute the correction move and wait for the next answer."""
        while True:
            if not self.wait(lambda: image in self.fits, wait_s, f"the FVC fit of the image at {iso(image)[11:19]}",
                             f"night: no FVC fit of the image at {iso(image)[11:19]} (field {field_id}): "
                             "the robots stay as they are"):
                return
            if self.fits[image] != FVC_CORRECT:
                return

            def correction():
                c = [s for s, m in self.moves.items() if s >= image and m[0] == MOVE_CORRECTION]
                return min(c) if c else None

            if not self.wait(lambda: correction() is not None, wait_s, "the FVC correction move",
                             f"night: no correction move after the FVC image at {iso(image)[11:19]}"):
                return
            end = self._execute_move(correction(), field_id, unfold=False, wait_s=wait_s)
            if end is None:
                return
            image = end

    def _execute_move(self, stamp, field_id, unfold, wait_s=30.0):
        """Wait for the move stamped ``stamp`` (the robot node plans it on the configuration's
        update, or on the fold request), advance the clock over it and wait for the robots to
        arrive. No move (moves off, or the robot node published none) costs nothing."""
        if not self.moves_on:
            return None
        if not self.wait(lambda: stamp in self.moves, wait_s, f"the robot move stamped {stamp}",
                         f"night: no robot move stamped {iso(stamp)[11:19]} for field {field_id} "
                         f"({'unfold' if unfold else 'fold'}): the robots stay where they are"):
            return None
        end = self.move_end(stamp)
        # the positioners took it (their fibres at the move's start): the clock may run over it
        if not self.wait(lambda: stamp in self.arrivals, wait_s, f"the positioners to take the move stamped {stamp}",
                         f"night: the positioners did not take the move stamped {iso(stamp)[11:19]} (refused?)"):
            return None
        self.advance(max(end, self.now_ns), field_id)
        self.wait(lambda: end in self.arrivals, wait_s, f"the robots to arrive at {iso(end)[11:19]}",
                  f"night: the positioners did not report the end of the move stamped {iso(stamp)[11:19]}")
        return end

    def move_end(self, stamp):
        """End (ns) of the robot move stamped ``stamp``."""
        return stamp + int(round(self.moves[stamp][1] * 1e9))

    def request_fold(self, republish=True):
        """Ask the robot node to fold the robots now. Returns the stamp of the fold trajectory, or
        None: folded already, refused, or no service (said in the log)."""
        if not self.fold_client.wait_for_service(timeout_sec=self.timeout):
            self.log("night: the robot node's fold service is not available: the robots are not folded")
            return None
        known = set(self.moves)
        fut = self.fold_client.call_async(self._trigger())
        self.spin_until(fut.done, self.timeout, "the robot node to fold", republish=republish)
        res = fut.result()
        if not res.success:
            self.log(f"night: fold refused: {res.message}")
            return None
        if res.message.startswith("already folded"):
            return None
        self.spin_until(lambda: set(self.moves) - known, 30.0, "the fold trajectory", republish=republish)
        return max(set(self.moves) - known)

    def _fold(self, field_id):
        """Fold the robots after a field (the robot node's ``fold`` service) and execute the fold."""
        if not self.moves_on:
            return
        stamp = self.request_fold()
        if stamp is not None:
            self._execute_move(stamp, field_id, unfold=False)
            self.moved_design = None

    @staticmethod
    def _trigger():
        from std_srvs.srv import Trigger

        return Trigger.Request()

    def _gap(self, t, slot):
        """Give up update ``t`` (a node is down): record what was missing, re-set the design when
        the design node is back with another field, and go on."""
        fid = slot.field.field_id
        missing = [name for name, ok in (("robot status", self.status_field.get(t) == fid),
                                         ("robot commands", t in self.seen[ROBOT_COMMANDS.name]),
                                         ("guider scale", t in self.seen[GUIDER_SCALE.name])) if not ok]
        self.gaps.append((t, fid, missing))
        self.log(f"night: update at {iso(t)[11:19]} of field {slot.field.name} incomplete after {self.gap_s:g} s "
                 f"(missing {', '.join(missing)}): gap, continuing")
        if self.design_field is not None and self.design_field != fid:
            self.log(f"night: the design node publishes field {self.design_field}, not {fid}: setting it again")
            try:
                self.set_design(slot.design_file)
            except NightInterrupted:
                raise
            except FPSError as exc:
                self.log(f"night: {exc}")

    def _run_paced(self, progress):
        observed = [s for s in self.slots if not s.skipped]
        sim = self.plan.align(observed[0].start_ns - int(WARMUP_S * 1e9))
        if self.design_field != observed[0].field.field_id:
            self.set_design(observed[0].design_file)
        self.set_clock(sim)
        wall, sim0 = time.monotonic(), sim
        for s in self.slots:
            w0 = time.monotonic()
            if s.skipped:
                progress and progress(s, 0.0)
                continue
            if s is not observed[0]:
                self.set_design(s.design_file)
            tick = lambda: self.set_clock(max(self.now_ns, sim0 + int(self.speed * (time.monotonic() - wall) * 1e9)))  # noqa: E731
            while self.now_ns < s.end_ns:
                self._check_stop()
                tick()
                self.executor.spin_once(timeout_sec=0.005)
            stamp = self.request_fold(republish=False) if self.moves_on else None
            if stamp is not None:  # let the clock run until the robots are folded
                end = self.move_end(stamp)
                while end not in self.arrivals:
                    self._check_stop()
                    tick()
                    self.executor.spin_once(timeout_sec=0.005)
            progress and progress(s, time.monotonic() - w0)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
