"""Simulated guide cameras: centroids of the design's guide stars as the true sky shows them.

Parameters: ``site``; ``true_scale`` (0 = the site's default), ``rotation`` (deg), ``offset_x`` /
``offset_y`` (mm, in the wok), ``noise_pix`` (Gaussian centroid noise, pixels), ``seed``;
``truth_time_s`` / ``truth_scale`` (optional table: a true scale varying with time, Unix seconds,
interpolated; overrides ``true_scale``, used by the night simulator). The noise of each exposure
is seeded by (seed, stamp), so a rerun gives the same centroids. (No hold for the field node is
needed: the field node uses the scale stamped before a boresight, joined by stamp -- contract v2.)
On every boresight it publishes GUIDER_CENTROIDS stamped with the boresight's stamp: the library's
wok positions at the true scale, rotated and offset, then wok -> guide pixels, plus noise.
"""

from fps_msgs_py import MessageError
from fps_msgs_py.topics import BORESIGHT, DESIGN_GUIDE_STARS, GUIDER_CENTROIDS

from ..errors import FPSError
from ._ros import FPSNode, finite, header_ns, non_negative, run
from .logic import CameraModel, FieldLogic, check_boresight_row


class CameraNode(FPSNode):
    def __init__(self, **kwargs):
        super().__init__("camera", **kwargs)
        inst = self.declare_instrument()
        self.declare("true_scale", 0.0, lambda v: v == 0.0 or (finite(v) and 0.9 < v < 1.1), "0 = the site's")
        self.declare("rotation", 0.0, finite, "true rotation, deg")
        self.declare("offset_x", 0.0, finite, "true offset along wok x, mm")
        self.declare("offset_y", 0.0, finite, "true offset along wok y, mm")
        self.declare("noise_pix", 0.05, non_negative, "centroid noise, pixels")
        self.declare("seed", 0, lambda v: isinstance(v, int) and v >= 0, "noise seed")
        self.declare("truth_time_s", [0.0], lambda v: all(finite(x) for x in v), "true scale table: Unix s")
        self.declare("truth_scale", [0.0], lambda v: all(finite(x) for x in v), "true scale table: scales")
        self.declare_freshness(watched=("boresight",))
        self.field = FieldLogic(inst)
        self.model = CameraModel(inst, true_scale=self.param("true_scale") or None, rotation=self.param("rotation"),
                                 offset_x=self.param("offset_x"), offset_y=self.param("offset_y"),
                                 noise_pix=self.param("noise_pix"), seed=self.param("seed"),
                                 scale_table=self._table())
        self.stars = None
        self.waiting = None  # a boresight whose design's guide stars have not arrived yet
        self.pub = self.create_publisher(GUIDER_CENTROIDS.msg_type, GUIDER_CENTROIDS.name, GUIDER_CENTROIDS.publisher_qos)
        self.create_subscription(DESIGN_GUIDE_STARS.msg_type, DESIGN_GUIDE_STARS.name, self.on_guide_stars,
                                 DESIGN_GUIDE_STARS.qos)
        self.create_subscription(BORESIGHT.msg_type, BORESIGHT.name, self.on_boresight, BORESIGHT.queued_qos)


    def _table(self):
        ts, sc = list(self.param("truth_time_s")), list(self.param("truth_scale"))
        return None if len(ts) < 2 else (ts, sc)

    def on_guide_stars(self, msg):
        super().on_guide_stars(msg)
        waiting, self.waiting = self.waiting, None
        if waiting is not None:
            self.on_boresight(waiting)

    def on_boresight(self, msg):
        try:
            row = BORESIGHT.from_msg(msg)[0]
            check_boresight_row(row)
            t = header_ns(msg)
            self.feed("boresight")
            if self.too_old("boresight", t):
                return
            stars = self.stars_of(row["design_id"])
            if stars is None:  # the exposure waits for its design's guide stars (the newest such boresight)
                self.waiting = msg
                self.problem("no_guide_stars", f"boresight of design {int(row['design_id'])} but not its guide "
                                               f"stars yet; waiting")
                return
            self.resolve("no_guide_stars")
            cols = self.model.centroids(self.field.observation(row, t, self.model.scale_at(t)), stars, t)
        except (MessageError, FPSError) as exc:
            self.problem("bad_boresight", f"ignored boresight: {exc}")
            return
        self.resolve("bad_boresight")
        self.pub.publish(GUIDER_CENTROIDS.to_msg(cols, t))


def main(args=None):
    run(CameraNode, args)


if __name__ == "__main__":
    main()
