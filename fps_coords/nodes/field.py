"""Field node: design targets -> wok positions for the published boresight and guider scale.

Parameters: ``site``; ``scale_min`` / ``scale_max`` (plausible guider scale range). Subscribes
the latched design field and targets, the boresight and the guider scale; on every boresight
publishes WOK_TARGETS stamped with the boresight's stamp (flags: outside field model, below
horizon, unassigned). Stale (older than the last used), malformed or out-of-range input is
reported once (log) and on /diagnostics and ignored; the last good state is kept.
"""

import math

import numpy as np

from fps_msgs_py import MessageError
from fps_msgs_py.diagnostics import flags_status
from fps_msgs_py.flags import WokTargetFlags
from fps_msgs_py.topics import BORESIGHT, DESIGN_FIELD, DESIGN_TARGETS, GUIDER_SCALE, WOK_TARGETS

from ..errors import FPSError
from ..instrument import Instrument
from ._ros import FPSNode, header_ns, positive, run
from .logic import FieldLogic, check_boresight_row
from .pointing import _site_ok


class FieldNode(FPSNode):
    def __init__(self, **kwargs):
        super().__init__("field", **kwargs)
        site = self.declare("site", "APO", _site_ok, "site name", read_only=True)
        metrology = self.declare("metrology", "", lambda v: isinstance(v, str),
                                 "metrology folder ('' = the site's shipped one)", read_only=True)
        self.declare("scale_min", 0.99, positive, "lowest plausible guider scale")
        self.declare("scale_max", 1.01, positive, "highest plausible guider scale")
        self.logic = FieldLogic(Instrument(site, metrology=metrology or None))
        self.scale = None  # None: the site's default
        self.field_id = None
        self.targets = None
        self.boresight = None
        self.last_ns = None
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
        self.scale = s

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
        self.boresight = (row, t)
        self.project(row, t)

    def project(self, row, t):
        if self.targets is None:
            self.problem("no_targets", "boresight received but no design targets yet")
            return
        if self.field_id is not None and int(row["field_id"]) != self.field_id:
            self.problem("field_mismatch", f"boresight of field {int(row['field_id'])} but the design is field "
                                           f"{self.field_id}; waiting")
            return
        try:
            cols = self.logic.compute(self.targets, row, t, self.scale)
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
