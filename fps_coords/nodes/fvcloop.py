"""The FVC loop of one wok as a plain class (no rclpy): what the FVC node does with each image.

:class:`FVCLoop` follows the robot node's moves (ROBOT_MOVES records): an unfold sets the
configuration -- expected angles = the move's end pose, the robots that reached a target are the
*assigned* ones, image 0 comes next; a correction move sets what the robots were last commanded
(the next image is the next iteration); a fold ends the configuration. Each image
(:meth:`FVCLoop.image`, centroids in FVC pixels) is fitted (:func:`fps_coords.fvc.measure`: the
similarity from the outer fiducials, the 13-term Zhao-Burge field from all, matching at 10 / 2.5 /
0.5 mm), the dome turbulence seen on the fiducials is removed (:func:`fps_coords.fvc.remove_turbulence`),
and the correction is computed (:func:`fps_coords.fvc.correct`: gain x (expected - measured) per
arm, clip, dead band). The loop stops when the 90th percentile offset of the assigned robots
measured is within ``target_p90_um`` (SDSS-V: 30 um) -- action FVC_DONE -- or when this was the
``max_images``-th image (FVC_GAVE_UP, SDSS-V: 2 images, one correction); otherwise the correction
is to be moved (FVC_CORRECT). A fit that fails gives FVC_FAILED and no correction.

Units: wok mm, offsets um, angles deg, pixels px.
"""

import time

import numpy as np

from fps_msgs_py.flags import FVCAction, MoveKind

from .. import fvc
from ..errors import InputError

FVC_DONE, FVC_CORRECT, FVC_GAVE_UP, FVC_FAILED = (int(a) for a in FVCAction)
MOVE_FOLD, MOVE_UNFOLD, MOVE_CORRECTION = (int(k) for k in MoveKind)
#: ZB terms of the FVC_FIT record (``zb_<term>`` columns: the default 13-term set).
FIT_TERMS = (0, 1, 2, 3, 4, 5, 6, 9, 20, 27, 28, 29, 30)
ACTION_NAMES = {FVC_DONE: "done", FVC_CORRECT: "correct", FVC_GAVE_UP: "gave up", FVC_FAILED: "failed"}


class FVCLoop:
    """The FVC measurement and correction loop.

    ``instrument``: the wok's :class:`fps_coords.instrument.Instrument`; ``guess``: the
    :class:`fps_coords.fvc.FVCTransform` the first image is matched through (the camera as
    designed); later images start from the previous fit. ``target_p90_um``, ``max_images``
    (>= 1), ``gain``, ``clip_deg``, ``dead_band_um``, ``remove_turbulence`` (bool) as in the
    module docstring."""

    def __init__(self, instrument, guess, *, target_p90_um=30.0, max_images=2, gain=1.0, clip_deg=15.0,
                 dead_band_um=5.0, remove_turbulence=True):
        self.inst = instrument
        self.guess = guess
        if not (np.isfinite(target_p90_um) and target_p90_um > 0):
            raise InputError(f"target_p90_um must be > 0 um, got {target_p90_um!r}")
        if int(max_images) < 1:
            raise InputError(f"max_images must be >= 1, got {max_images!r}")
        self.target_p90_um, self.max_images = float(target_p90_um), int(max_images)
        self.gain, self.clip_deg, self.dead_band_um = float(gain), float(clip_deg), float(dead_band_um)
        self.remove_turbulence = bool(remove_turbulence)
        if FIT_TERMS != tuple(guess.terms) and guess.coeffs.any():
            raise InputError(f"the guess transform's ZB terms {guess.terms} are not the record's {FIT_TERMS}")
        self.positioner_id = np.asarray(instrument.robots.positioner_id, np.int64)
        self.fiducial_xy = np.asarray(instrument.fiducials.xy, float)
        self.config = None  # the configuration being measured (dict), None when folded
        self.last_transform = None

    # ------------------------------------------------------------------ moves
    def on_move(self, rows, stamp_ns):
        """A ROBOT_MOVES record (structured rows, RobotTable order) stamped ``stamp_ns``. Returns a
        line saying what changed (or None)."""
        kind = int(rows["unfold"][0]) if len(rows) else -1
        ids = np.asarray(rows["positioner_id"], np.int64)
        if len(rows) and not np.array_equal(ids, self.positioner_id):
            raise InputError("robot move rows are not the wok's robots in RobotTable order")
        a, b = np.asarray(rows["target_alpha"], float), np.asarray(rows["target_beta"], float)
        if kind == MOVE_UNFOLD:
            x, y, _ = self.inst.convert(a, b, from_frame="positioner", to_frame="wok", robot=self.positioner_id,
                                        fiber="metrology")
            self.config = dict(field_id=int(rows["field_id"][0]), design_id=int(rows["design_id"][0]),
                               config_stamp_ns=int(rows["config_stamp_ns"][0]), move_stamp_ns=int(stamp_ns),
                               expected_alpha=a.copy(), expected_beta=b.copy(), commanded_alpha=a.copy(),
                               commanded_beta=b.copy(), assigned=np.asarray(rows["status"]) == 0,
                               expected_xy=np.stack([x, y], -1), iteration=0, finished=False)
            return f"configuration of design {self.config['design_id']}: {int(self.config['assigned'].sum())} assigned"
        if kind == MOVE_CORRECTION and self.config is not None \
                and int(rows["config_stamp_ns"][0]) == self.config["config_stamp_ns"]:
            c = self.config
            c["commanded_alpha"], c["commanded_beta"], c["move_stamp_ns"] = a.copy(), b.copy(), int(stamp_ns)
            return f"correction {c['iteration']} of design {c['design_id']}"
        if kind == MOVE_FOLD:
            self.config = None
            return "folded"
        return None

    # ------------------------------------------------------------------ images
    def lineage(self):
        c = self.config
        return dict(field_id=c["field_id"], design_id=c["design_id"], config_stamp_ns=c["config_stamp_ns"],
                    move_stamp_ns=c["move_stamp_ns"], iteration=c["iteration"])

    def expects(self, move_stamp_ns):
        """Why an image of the end of the move stamped ``move_stamp_ns`` is not to be measured
        (a string), or None when it is."""
        c = self.config
        if c is None:
            return "no configuration (the robots are folded)"
        if c["finished"]:
            return f"the loop of design {c['design_id']} has finished"
        if int(move_stamp_ns) != c["move_stamp_ns"]:
            return f"it images the move stamped {int(move_stamp_ns)} ns, the last move is stamped {c['move_stamp_ns']} ns"
        return None

    def image(self, centroids):
        """Measure one image of the current configuration: ``centroids`` (C, 2) px. Returns
        ``(measured, fit)``: FVC_MEASURED columns (None when the fit failed) and the FVC_FIT row
        (dict of scalars, lineage included)."""
        c = self.config
        if c is None:
            raise InputError("no configuration to measure: the robots are folded")
        t0 = time.perf_counter()
        lin = self.lineage()
        n_img = c["iteration"] + 1
        c["iteration"] = n_img
        # the previous image's fit, then (if that misled) the camera as designed
        guesses = [g for g in (self.last_transform, self.guess) if g is not None]
        for guess in guesses:
            try:
                m = fvc.measure(centroids, self.fiducial_xy, c["expected_xy"], guess=guess,
                                positioner_id=self.positioner_id)
                break
            except fvc.FVCFitError as exc:
                why = str(exc)
        else:
            c["finished"] = True
            return None, self._fit_row(None, None, None, lin, FVC_FAILED, time.perf_counter() - t0, why)
        self.last_transform = m.transform
        mx, my = m.measured_xy[:, 0], m.measured_xy[:, 1]
        tx = np.zeros(len(mx))
        ty = np.zeros(len(mx))
        if self.remove_turbulence:
            used = m.fiducial_used
            turb = fvc.remove_turbulence(mx, my, m.fiducial_measured_xy[used], self.fiducial_xy[used])
            mx, my = turb.x, turb.y
            tx, ty = np.nan_to_num(turb.dx) * 1e3, np.nan_to_num(turb.dy) * 1e3
        corr = fvc.correct(self.inst, self.positioner_id, c["expected_alpha"], c["expected_beta"], mx, my,
                           commanded_alpha=c["commanded_alpha"], commanded_beta=c["commanded_beta"], dark=m.dark,
                           ambiguous=m.ambiguous, active=c["assigned"], gain=self.gain, clip_deg=self.clip_deg,
                           dead_band_um=self.dead_band_um)
        off = corr.offset_um[c["assigned"]]
        off = off[np.isfinite(off)]
        p90 = float(np.percentile(off, 90)) if len(off) else float("nan")
        if len(off) and p90 <= self.target_p90_um:
            action = FVC_DONE
        elif n_img >= self.max_images or not corr.corrected.any():
            action = FVC_GAVE_UP
        else:
            action = FVC_CORRECT
        move = corr.corrected if action == FVC_CORRECT else np.zeros(len(mx), bool)
        if action != FVC_CORRECT:
            c["finished"] = True
        measured = dict(
            positioner_id=self.positioner_id.astype(np.int32), expected_x=c["expected_xy"][:, 0],
            expected_y=c["expected_xy"][:, 1], measured_x=mx, measured_y=my, offset_um=corr.offset_um,
            expected_alpha=c["expected_alpha"], expected_beta=c["expected_beta"], measured_alpha=corr.measured_alpha,
            measured_beta=corr.measured_beta, commanded_alpha=c["commanded_alpha"],
            commanded_beta=c["commanded_beta"], new_alpha=np.where(move, corr.alpha, c["commanded_alpha"]),
            new_beta=np.where(move, corr.beta, c["commanded_beta"]), flags=corr.flags.astype(np.uint32),
            assigned=c["assigned"].astype(np.uint8), correct=move.astype(np.uint8), turbulence_x_um=tx,
            turbulence_y_um=ty, **{k: np.full(len(mx), v) for k, v in lin.items()})
        turb_rms = float(np.sqrt(np.mean(tx ** 2 + ty ** 2)))  # 0 when not removed
        fit = self._fit_row(m, off, int(move.sum()), lin, action, time.perf_counter() - t0, "", turb_rms=turb_rms)
        return measured, fit

    def _fit_row(self, m, off, n_corrected, lin, action, seconds, why, turb_rms=0.0):
        nan = float("nan")
        row = dict(action=action, scale=nan, rotation=nan, reflected=0, translation_x=nan, translation_y=nan,
                   **{f"zb_{k}": nan for k in FIT_TERMS}, fiducial_rms_um=nan, n_fiducials=0, n_centroids=0,
                   n_matched=0, n_dark=0, n_ambiguous=0, n_spurious=0,
                   n_assigned=int(self.config["assigned"].sum()),
                   rms_um=nan, p90_um=nan, max_um=nan, n_corrected=0, turbulence_rms_um=turb_rms, compute_s=seconds,
                   **lin)
        row["why"] = why
        if m is None:
            return row
        t = m.transform
        coeffs = dict(zip(t.terms, t.coeffs))
        k = m.counts
        row.update(scale=t.scale, rotation=t.rotation, reflected=int(t.reflected), translation_x=t.translation[0],
                   translation_y=t.translation[1], **{f"zb_{j}": float(coeffs.get(j, 0.0)) for j in FIT_TERMS},
                   fiducial_rms_um=m.fiducial_rms_um, n_fiducials=k["fiducials_used"], n_centroids=k["centroids"],
                   n_matched=k["matched"], n_dark=k["dark"], n_ambiguous=k["ambiguous"], n_spurious=k["spurious"],
                   n_corrected=n_corrected)
        if len(off):
            row.update(rms_um=float(np.sqrt(np.mean(off ** 2))), p90_um=float(np.percentile(off, 90)),
                       max_um=float(off.max()))
        return row
