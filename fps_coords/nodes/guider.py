"""Guider node: expected guide-star pixels and the filtered plate scale.

Parameters: ``site``; ``default_scale`` (0 = the site's); the filter of
:class:`fps_coords.nodes.logic.GuiderModel`: ``min_stars``, ``max_rms_mm``, ``max_jump_ppm``,
``min_points``, ``max_age_s``, ``recency_s``, ``clip_sigma``, ``max_step_ppm``.

On every boresight it publishes GUIDER_EXPECTED (pixels per GFA at the applied scale). On
centroids (matched by catalog_id to the expected stars of the boresight with the same stamp)
it fits scale/rotation/offset in the wok, updates the filtered scale and publishes
GUIDER_SCALE (latched; an initial row with the default scale at start-up).
"""

import collections
import math

import numpy as np

from fps_msgs_py.topics import BORESIGHT, DESIGN_FIELD, DESIGN_GUIDE_STARS, GUIDER_CENTROIDS, GUIDER_EXPECTED, \
    GUIDER_SCALE

from ..errors import FPSError
from ._ros import FPSNode, header_ns, non_negative, positive, run
from .logic import FieldLogic, GuiderModel, check_boresight_row, expected_guide_pixels, match_by_catalog_id

_KEEP = 32  # boresights remembered for matching centroids by stamp


class GuiderNode(FPSNode):
    def __init__(self, **kwargs):
        super().__init__("guider", **kwargs)
        inst = self.declare_instrument()
        self.declare("default_scale", 0.0, lambda v: v == 0.0 or positive(v), "fallback scale; 0 = the site's")
        is_int = lambda v: isinstance(v, int) and v >= 1  # noqa: E731
        self.declare("min_stars", 4, is_int, "fewest stars in a fit")
        self.declare("max_rms_mm", 0.05, positive, "largest accepted fit RMS, mm")
        self.declare("max_jump_ppm", 2000.0, positive, "largest accepted scale change, ppm")
        self.declare("min_points", 3, is_int, "fewest fits in the history to move the scale")
        self.declare("max_age_s", 600.0, positive, "oldest fit used, s")
        self.declare("recency_s", 120.0, positive, "e-folding time of the recency weights, s")
        self.declare("clip_sigma", 3.0, positive, "sigma clip of the history")
        self.declare("max_step_ppm", 100.0, non_negative, "largest applied change per update, ppm")
        self.declare_freshness(watched=("boresight", "centroids"))
        self.field = FieldLogic(inst)
        self.model = GuiderModel(inst, **self._model_kwargs())
        self.add_post_set_parameters_callback(self._after_set)
        self.stars = None
        self.field_id = -1
        self.boresights = collections.OrderedDict()  # stamp ns -> boresight row
        self.waiting = set()  # stamps of boresights waiting for their design's guide stars
        self.pending = collections.OrderedDict()  # stamp ns -> centroid rows waiting for their boresight
        self.last_ns = None
        self.expected_pub = self.create_publisher(GUIDER_EXPECTED.msg_type, GUIDER_EXPECTED.name, GUIDER_EXPECTED.publisher_qos)
        self.scale_pub = self.create_publisher(GUIDER_SCALE.msg_type, GUIDER_SCALE.name, GUIDER_SCALE.qos)
        self.create_subscription(DESIGN_FIELD.msg_type, DESIGN_FIELD.name, self.on_field_id, DESIGN_FIELD.qos)
        self.create_subscription(DESIGN_GUIDE_STARS.msg_type, DESIGN_GUIDE_STARS.name, self.on_guide_stars,
                                 DESIGN_GUIDE_STARS.qos)
        self.create_subscription(BORESIGHT.msg_type, BORESIGHT.name, self.on_boresight, BORESIGHT.queued_qos)
        self.create_subscription(GUIDER_CENTROIDS.msg_type, GUIDER_CENTROIDS.name, self.on_centroids,
                                 GUIDER_CENTROIDS.qos)
        self.publish_scale(dict(scale=math.nan, rotation=math.nan, offset_x=math.nan, offset_y=math.nan, rms=math.nan,
                                n_stars=0, accepted=0, applied_scale=self.model.applied_scale), max(self.now_ns(), 0))

    def _model_kwargs(self):
        names = ("min_stars", "max_rms_mm", "max_jump_ppm", "min_points", "max_age_s", "recency_s", "clip_sigma",
                 "max_step_ppm")
        kw = {n: self.param(n) for n in names}
        kw["default_scale"] = self.param("default_scale") or None
        return kw

    def on_clock_reset(self):
        self.last_ns = None  # replayed or restarted time: the exposures start again

    def _after_set(self, params):
        kw = self._model_kwargs()
        default = kw.pop("default_scale")
        for k, v in kw.items():
            setattr(self.model, k, v)
        if default is not None:
            self.model.default_scale = default

    def on_guide_stars(self, msg):
        super().on_guide_stars(msg)
        # boresights (and their centroids) that waited for these guide stars: joined by design
        for t, row in list(self.boresights.items()):
            if t in self.waiting and self.stars_of(row["design_id"]) is not None:
                self.waiting.discard(t)
                self.answer(row, t)

    def on_boresight(self, msg):
        rows = self.decode(BORESIGHT, msg, "bad_boresight", "boresight", lambda r: check_boresight_row(r[0]))
        if rows is None:
            return
        row = rows[0]
        t = header_ns(msg)
        self.feed("boresight")
        if self.too_old("boresight", t):
            return
        self.boresights[t] = row
        while len(self.boresights) > _KEEP:
            self.boresights.popitem(last=False)
        self.waiting &= set(self.boresights)
        if self.stars_of(row["design_id"]) is None:
            self.waiting.add(t)
            self.problem("no_guide_stars", f"boresight of design {int(row['design_id'])} received but not its "
                                           f"guide stars yet; waiting")
            return
        self.answer(row, t)

    def answer(self, row, t):
        self.resolve("no_guide_stars")
        try:
            expected, on = self.expected(row, t)
        except FPSError as exc:
            self.problem("expected", f"cannot compute expected pixels: {exc}")
            return
        self.resolve("expected")
        self.expected_pub.publish(GUIDER_EXPECTED.to_msg({k: v[on] for k, v in expected.items()}, t))
        if t in self.pending:
            self.fit(self.pending.pop(t), t)

    def expected(self, row, t):
        obs = self.field.observation(row, t, self.model.applied_scale)
        return expected_guide_pixels(self.field.inst, obs, self.stars_of(row["design_id"]))

    def on_centroids(self, msg):
        rows = self.decode(GUIDER_CENTROIDS, msg, "bad_centroids", "centroids")
        if rows is None:
            return
        t = header_ns(msg)
        self.feed("centroids")
        if self.too_old("centroids", t):
            return
        if self.last_ns is not None and t <= self.last_ns:
            self.problem("stale_centroids", f"ignored centroids stamped {t} ns, not after {self.last_ns} ns")
            return
        self.resolve("stale_centroids")
        cols = {n: rows[n] for n in rows.dtype.names}
        if t not in self.boresights or self.stars_of(self.boresights[t]["design_id"]) is None:
            self.pending[t] = cols  # the boresight of this exposure has not arrived yet
            while len(self.pending) > 4:
                self.pending.popitem(last=False)
            return
        self.fit(cols, t)

    def fit(self, cols, t):
        design = int(self.boresights[t]["design_id"])
        other = sorted(set(np.asarray(cols["design_id"]).tolist()) - {design})
        if other:
            self.problem("design_mismatch", f"ignored centroids stamped {t} ns: design {other} but the boresight's "
                                            f"is {design}")
            return
        self.resolve("design_mismatch")
        try:
            expected, on = self.expected(self.boresights[t], t)
            ie, im = match_by_catalog_id({k: v[on] for k, v in expected.items()}, cols)
            e = {k: v[on] for k, v in expected.items()}
            out = self.model.update(t * 1e-9, e["gfa_id"][ie], np.column_stack([e["x_pix"][ie], e["y_pix"][ie]]),
                                    np.column_stack([cols["x_pix"][im], cols["y_pix"][im]]),
                                    self.model.applied_scale)
        except FPSError as exc:
            self.problem("fit", f"cannot fit the guide stars: {exc}")
            return
        self.resolve("fit")
        self.last_ns = t
        if not out["accepted"]:
            self.problem("fit_rejected", f"fit rejected: {out['n_stars']} stars, rms {out['rms']:.4g} mm, "
                                         f"scale {out['scale']:.8f} vs applied {self.model.applied_scale:.8f}",
                         stamp_ns=t)
        else:
            self.resolve("fit_rejected")
        self.publish_scale(out, t, design=design, field_id=int(self.boresights[t]["field_id"]))

    def publish_scale(self, out, t, design=-1, field_id=None):
        """Lineage: the row names the exposure (``exposure_ns`` = the centroids' stamp; 0 for the
        start-up row) and the design whose guide stars were fitted."""
        fid = self.field_id if field_id is None else field_id
        self.scale_pub.publish(GUIDER_SCALE.to_msg({"field_id": [fid], **{k: [v] for k, v in out.items()},
                                                    "design_id": [int(design)],
                                                    "exposure_ns": [int(t) if design >= 0 else 0]}, t))


def main(args=None):
    run(GuiderNode, args)


if __name__ == "__main__":
    main()
