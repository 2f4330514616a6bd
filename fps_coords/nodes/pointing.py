"""Pointing node: the boresight (alt, az, parallactic angle, hour angle) of the current field.

Parameters: ``site`` ("APO"/"LCO"), ``field_id``, ``design_id``, ``ra``, ``dec``, ``position_angle`` (deg; the
field until a design field arrives), ``rate_hz`` (publication rate, ROS clock: sim time works
with ``use_sim_time``), ``altitude_limit`` (deg; default the site's). Subscribes the latched
design field: a new field is published at once. Publishes BORESIGHT (latched) stamped with the
clock time it is computed for, naming the design it points for (``design_id``; -1 for the
parameter field); one boresight per stamp (a field change at the clock reading of the last tick
is computed for 1 ns later); nothing while the clock reads 0 (sim time not started).
"""

import math

from fps_msgs_py import BoresightFlags, MessageError
from fps_msgs_py.topics import BORESIGHT, DESIGN_FIELD

from ..errors import FPSError
from ..sites import get_site
from ._ros import FPSNode, finite, positive, run, site_ok
from .logic import PointingLogic, StampSequencer


class PointingNode(FPSNode):
    def __init__(self, **kwargs):
        super().__init__("pointing", **kwargs)
        site = self.declare("site", "APO", site_ok, "site name", read_only=True)
        self.declare("field_id", 0, lambda v: isinstance(v, int), "field id of the parameter field")
        self.declare("design_id", -1, lambda v: isinstance(v, int) and v >= -1,
                     "design of the parameter field (-1: none; the night sets its first design)")
        self.declare("ra", 35.0, lambda v: finite(v) and 0 <= v < 360, "field centre ra, ICRS deg")
        self.declare("dec", 20.0, lambda v: finite(v) and -90 <= v <= 90, "field centre dec, ICRS deg")
        self.declare("position_angle", 12.0, finite, "position angle, deg")
        self.declare("rate_hz", 1.0, lambda v: positive(v) and v <= 100, "publication rate, Hz (0, 100]")
        self.declare("altitude_limit", get_site(site).altitude_limit, lambda v: finite(v) and -90 <= v <= 90,
                     "lowest altitude observed, deg")
        self.field = dict(field_id=self.param("field_id"), ra=self.param("ra"), dec=self.param("dec"),
                          position_angle=self.param("position_angle"), design_id=self.param("design_id"))
        self.stamps = StampSequencer()
        self.pub = self.create_publisher(BORESIGHT.msg_type, BORESIGHT.name, BORESIGHT.qos)
        self.create_subscription(DESIGN_FIELD.msg_type, DESIGN_FIELD.name, self.on_field, DESIGN_FIELD.qos)
        self.timer = self.create_timer(1.0 / self.param("rate_hz"), self.tick)
        self.add_post_set_parameters_callback(self._after_set)
        self.below = False

    def _after_set(self, params):
        names = {p.name for p in params}
        if "rate_hz" in names:
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(1.0 / self.param("rate_hz"), self.tick)
        if names & {"field_id", "ra", "dec", "position_angle", "design_id"}:
            self.field = {k: self.param(k) for k in ("field_id", "ra", "dec", "position_angle", "design_id")}
            self.tick(change=True)

    def on_field(self, msg):
        try:
            row = DESIGN_FIELD.from_msg(msg)[0]
            field = dict(field_id=int(row["field_id"]), ra=float(row["ra"]), dec=float(row["dec"]),
                         position_angle=float(row["position_angle"]), design_id=int(row["design_id"]))
            if not (math.isfinite(field["ra"]) and -90 <= field["dec"] <= 90 and math.isfinite(field["position_angle"])):
                raise MessageError(f"field ra/dec/position_angle out of range: {field}")
        except MessageError as exc:
            self.problem("bad_field", f"ignored design field: {exc}")
            return
        self.resolve("bad_field")
        if field == self.field:
            return  # the field already pointed at (the latched design of the parameter field): no new boresight
        self.field = field
        self.get_logger().info(f"field {field['field_id']} (design {field['design_id']}): ra {field['ra']} dec {field['dec']} "
                               f"pa {field['position_angle']}")
        self.tick(change=True)

    def tick(self, change=False):
        now = self.now_ns()
        if now <= 0:
            return  # sim time not started yet
        last = self.stamps.last_ns
        if not change and last is not None and last - self.stamps.jump_ns < now <= last:
            return  # a timer tick at a clock reading already published (a clock jump fires timers twice)
        # One boresight per stamp: a field change at the clock reading of the last tick is stamped
        # (and computed for) 1 ns later.
        t = self.stamps.next(now)
        try:
            row = PointingLogic(self.param("site"), self.param("altitude_limit")).compute(time_ns=t, **self.field)
        except FPSError as exc:
            self.problem("boresight", f"cannot compute the boresight: {exc}")
            return
        self.resolve("boresight")
        flags = BoresightFlags(row["flags"])
        if flags & BoresightFlags.BELOW_ALT_LIMIT:
            if not self.below:
                self.get_logger().warning(f"field {row['field_id']} at alt {row['alt']:.2f} deg is below the "
                                          f"altitude limit {self.param('altitude_limit')} deg ({flags!r})")
            self.below = True
        else:
            self.below = False
        self.pub.publish(BORESIGHT.to_msg({k: [v] for k, v in row.items()}, t))


def main(args=None):
    run(PointingNode, args)


if __name__ == "__main__":
    main()
