"""Field node: design targets -> wok positions for the published boresight and guider scale.

Parameters: ``site``, ``metrology``; ``scale_min`` / ``scale_max`` (plausible guider scale range);
``scale_wait_s`` (wall seconds a boresight may wait for the guider's scale of the previous one);
``max_input_age_s`` / ``watchdog_s`` (freshness, node clock; 0 = off).

Joins by identity (contract v2, :class:`fps_coords.nodes.logic.FieldJoin`): a boresight names its
design and is projected with that design's targets only (waiting for them if they have not come);
the guider scale in force is the newest one stamped before the boresight. Publishes WOK_TARGETS
stamped with the boresight's stamp, with the design id and the scale used (value and stamp) on
every row (flags: outside field model, below horizon, unassigned). Stale (not after the last
boresight used), too old, malformed or out-of-range input is reported (log once, /diagnostics every
time) and ignored; the last good state is kept. A clock that jumps backwards resets the order.
"""

import math

import numpy as np
from rclpy.clock import Clock, ClockType

from fps_msgs_py import MessageError
from fps_msgs_py.diagnostics import flags_status
from fps_msgs_py.flags import WokTargetFlags
from fps_msgs_py.topics import BORESIGHT, DESIGN_TARGETS, GUIDER_SCALE, WOK_TARGETS

from ._ros import FPSNode, finite, header_ns, positive, run
from .logic import FieldJoin, FieldLogic, check_boresight_row


class FieldNode(FPSNode):
    def __init__(self, **kwargs):
        super().__init__("field", **kwargs)
        inst = self.declare_instrument()
        self.declare("scale_min", 0.99, positive, "lowest plausible guider scale")
        self.declare("scale_max", 1.01, positive, "highest plausible guider scale")
        self.declare("scale_wait_s", 0.0, lambda v: finite(v) and v >= 0,
                     "wall seconds a boresight may wait for the guider scale of the previous one (0: never)")
        self.declare_freshness(watched=("boresight",))
        self.logic = FieldLogic(inst)
        self.join = FieldJoin(self.logic, wait_s=self.param("scale_wait_s"), max_age_s=self.param("max_input_age_s"))
        self.add_post_set_parameters_callback(self._after_set)
        # A steady (wall) clock: on sim time in lockstep the ROS clock stands still while we wait.
        self.create_timer(0.05, lambda: self.apply(self.join.poll()), clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.pub = self.create_publisher(WOK_TARGETS.msg_type, WOK_TARGETS.name, WOK_TARGETS.publisher_qos)
        self.create_subscription(DESIGN_TARGETS.msg_type, DESIGN_TARGETS.name, self.on_targets, DESIGN_TARGETS.qos)
        self.create_subscription(GUIDER_SCALE.msg_type, GUIDER_SCALE.name, self.on_scale, GUIDER_SCALE.qos)
        self.create_subscription(BORESIGHT.msg_type, BORESIGHT.name, self.on_boresight, BORESIGHT.queued_qos)

    def _after_set(self, params):
        self.join.wait_s = self.param("scale_wait_s")
        self.join.gate.max_age_s = self.param("max_input_age_s")

    def on_clock_reset(self):
        self.join.reset()

    @property
    def targets(self):
        """Targets of the newest design received (None before any)."""
        return next(reversed(self.join.targets.values())) if self.join.targets else None

    def apply(self, events):
        for ev in events:
            if ev[0] == "publish":
                _, t, cols = ev
                self.pub.publish(WOK_TARGETS.to_msg(cols, t))
                bad = int(WokTargetFlags.OUTSIDE_FIELD_MODEL | WokTargetFlags.BELOW_HORIZON)
                if np.any(cols["flags"] & bad):
                    self.publish_status(flags_status("field: wok target flags", cols["flags"] & bad,
                                                     cols["catalog_id"], WokTargetFlags, id_name="catalog_id"), t)
            elif ev[0] == "problem":
                self.problem(ev[1], ev[2])
            else:
                self.resolve(ev[1])

    def on_targets(self, msg):
        # The join inside decode's check: "bad_targets" clears only on targets the join accepts.
        self.decode(DESIGN_TARGETS, msg, "bad_targets", "design targets",
                    lambda rows: self.apply(self.join.add_targets({n: rows[n] for n in rows.dtype.names})))

    def on_scale(self, msg):
        try:
            row = GUIDER_SCALE.from_msg(msg)[0]
            s = float(row["applied_scale"])
            if not (math.isfinite(s) and self.param("scale_min") <= s <= self.param("scale_max")):
                raise MessageError(f"applied_scale {s!r} is outside [{self.param('scale_min')}, "
                                   f"{self.param('scale_max')}]")
        except MessageError as exc:
            self.problem("bad_scale", f"ignored guider scale: {exc}")
            return
        self.resolve("bad_scale")
        self.apply(self.join.add_scale(header_ns(msg), s, exposure_ns=int(row["exposure_ns"])))

    def on_boresight(self, msg):
        rows = self.decode(BORESIGHT, msg, "bad_boresight", "boresight", lambda r: check_boresight_row(r[0]))
        if rows is None:
            return
        self.feed("boresight")
        if self.count_publishers(GUIDER_SCALE.name) > 0:
            self.join.guider_present()
        self.apply(self.join.add_boresight(rows[0], header_ns(msg), self.now_ns()))


def main(args=None):
    run(FieldNode, args)


if __name__ == "__main__":
    main()
