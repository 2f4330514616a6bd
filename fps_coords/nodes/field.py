"""Field node: design targets -> wok positions for the published boresight and guider scale.

Parameters: ``site``; ``scale_min`` / ``scale_max`` (plausible guider scale range);
``scale_wait_s`` (wall seconds a boresight may wait for the guider's scale of the previous one).
Subscribes the latched design field and targets, the boresight and the guider scale; on every
boresight publishes WOK_TARGETS stamped with the boresight's stamp (flags: outside field model,
below horizon, unassigned). The scale in force at a boresight is the newest guider scale stamped
before it; when the guider has been answering every boresight, a boresight waits (up to
``scale_wait_s``) for the answer to the previous one, so a run's result depends on the stamps only,
not on the order in which messages happen to arrive. Stale (older than the last used), malformed or out-of-range input is
reported once (log) and on /diagnostics and ignored; the last good state is kept.
"""

import bisect
import math
import time

import numpy as np
from rclpy.clock import Clock, ClockType

from fps_msgs_py import MessageError
from fps_msgs_py.diagnostics import flags_status
from fps_msgs_py.flags import WokTargetFlags
from fps_msgs_py.topics import BORESIGHT, DESIGN_FIELD, DESIGN_TARGETS, GUIDER_SCALE, WOK_TARGETS

from ..errors import FPSError
from ._ros import FPSNode, finite, header_ns, positive, run
from .logic import FieldLogic, check_boresight_row


#: Guider scales kept (by stamp) to pick the one in force at a boresight's time.
_KEEP_SCALES = 64


class FieldNode(FPSNode):
    def __init__(self, **kwargs):
        super().__init__("field", **kwargs)
        inst = self.declare_instrument()
        self.declare("scale_min", 0.99, positive, "lowest plausible guider scale")
        self.declare("scale_max", 1.01, positive, "highest plausible guider scale")
        self.declare("scale_wait_s", 1.0, lambda v: finite(v) and v >= 0,
                     "wall seconds a boresight may wait for the guider scale of the previous one (0: never)")
        self.logic = FieldLogic(inst)
        self.scales = []  # (stamp ns, applied scale) of the guider, oldest first, bounded
        self.field_id = None
        self.targets = None
        self.boresight = None
        self.last_ns = None
        self.pending = None  # (row, t, previous stamp, wall deadline) of a boresight waiting for the guider
        self.prev_stamp = None  # stamp of the boresight before the current one
        # A steady (wall) clock: on sim time in lockstep the ROS clock stands still while we wait.
        self.create_timer(0.05, self._check_pending, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.pub = self.create_publisher(WOK_TARGETS.msg_type, WOK_TARGETS.name, WOK_TARGETS.qos)
        self.create_subscription(DESIGN_FIELD.msg_type, DESIGN_FIELD.name, self.on_field_id, DESIGN_FIELD.qos)
        self.create_subscription(DESIGN_TARGETS.msg_type, DESIGN_TARGETS.name, self.on_targets, DESIGN_TARGETS.qos)
        self.create_subscription(GUIDER_SCALE.msg_type, GUIDER_SCALE.name, self.on_scale, GUIDER_SCALE.qos)
        self.create_subscription(BORESIGHT.msg_type, BORESIGHT.name, self.on_boresight, BORESIGHT.qos)

    def on_targets(self, msg):
        rows = self.decode(DESIGN_TARGETS, msg, "bad_targets", "design targets")
        if rows is None:
            return
        self.targets = {n: rows[n] for n in rows.dtype.names}
        if self.boresight is not None:
            self.project(*self.boresight)

    def on_scale(self, msg):
        try:
            s = float(GUIDER_SCALE.from_msg(msg)[0]["applied_scale"])
            if not (math.isfinite(s) and self.param("scale_min") <= s <= self.param("scale_max")):
                raise MessageError(f"applied_scale {s!r} is outside [{self.param('scale_min')}, "
                                   f"{self.param('scale_max')}]")
        except MessageError as exc:
            self.problem("bad_scale", f"ignored guider scale: {exc}")
            return
        self.resolve("bad_scale")
        bisect.insort(self.scales, (header_ns(msg), s))
        del self.scales[:-_KEEP_SCALES]
        self._check_pending()

    def scale_for(self, t):
        """The newest guider scale stamped strictly before ``t`` (ns); None (the site default) if none.

        Using the stamp, not the arrival order, makes a run reproducible: the guider's scale for the
        exposure at t (computed from the centroids of t) may arrive before or after the boresight of
        t itself, depending on load; either way boresight t uses the scale of the exposures before it.
        """
        k = bisect.bisect_left(self.scales, (t, -math.inf))
        return self.scales[k - 1][1] if k else None

    def on_boresight(self, msg):
        rows = self.decode(BORESIGHT, msg, "bad_boresight", "boresight", lambda r: check_boresight_row(r[0]))
        if rows is None:
            return
        row = rows[0]
        t = header_ns(msg)
        if self.last_ns is not None and t < self.last_ns:
            self.problem("stale_boresight", f"ignored boresight stamped {t} ns, older than {self.last_ns} ns")
            return
        self.resolve("stale_boresight")
        prev, before = (self.boresight[1] if self.boresight is not None else None), self.prev_stamp
        self.prev_stamp = prev
        self.boresight = (row, t)
        wait = self.param("scale_wait_s")
        newest = self.scales[-1][0] if self.scales else None
        if (wait > 0 and newest is not None and prev is not None and before is not None
                and before <= newest < prev < t):
            # The guider has been answering every boresight (it answered the one before the
            # previous) and its scale for the previous one is still on the way: wait for it, so
            # the scale in force is a function of the stamps only, not of arrival order.
            self.pending = (row, t, prev, time.monotonic() + wait)
            return
        self.pending = None
        self.project(row, t)

    def _check_pending(self):
        if self.pending is None:
            return
        row, t, prev, deadline = self.pending
        arrived = bool(self.scales) and self.scales[-1][0] >= prev
        if arrived or time.monotonic() >= deadline:
            if not arrived:
                self.problem("scale_late", f"no guider scale for the boresight stamped {prev} ns within "
                                           f"{self.param('scale_wait_s')} s; using the newest one")
            self.pending = None
            self.project(row, t)

    def project(self, row, t):
        if self.targets is None:
            self.problem("no_targets", "boresight received but no design targets yet")
            return
        if self.field_id is None:
            # Targets without their design field: the boresight may be of another field (the
            # pointing node's start-up parameters), and projecting would send robots astray.
            self.problem("no_design_field", "design targets received but not yet the design field; waiting")
            return
        if int(row["field_id"]) != self.field_id:
            self.problem("field_mismatch", f"boresight of field {int(row['field_id'])} but the design is field "
                                           f"{self.field_id}; waiting")
            return
        try:
            cols = self.logic.compute(self.targets, row, t, self.scale_for(t))
        except FPSError as exc:
            self.problem("projection", f"cannot project the targets: {exc}")
            return
        self.last_ns = t
        self.pub.publish(WOK_TARGETS.to_msg(cols, t))
        bad = int(WokTargetFlags.OUTSIDE_FIELD_MODEL | WokTargetFlags.BELOW_HORIZON)
        if np.any(cols["flags"] & bad):
            self.publish_status(flags_status("field: wok target flags", cols["flags"] & bad, cols["catalog_id"],
                                             WokTargetFlags, id_name="catalog_id"), t)


def main(args=None):
    run(FieldNode, args)


if __name__ == "__main__":
    main()
