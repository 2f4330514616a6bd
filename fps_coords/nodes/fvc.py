"""FVC node: fits each Fibre Viewing Camera image and computes the correction of the robots
(:class:`fps_coords.nodes.fvcloop.FVCLoop` over :mod:`fps_coords.fvc`).

Parameters: ``site``; the camera as designed, the starting guess of the first fit:
``pixel_scale`` (mm/px, 0.12), ``rotation`` (deg, 0.5), ``centre_x`` / ``centre_y`` (px, 3000),
``reflect``; the loop: ``target_p90_um`` (30: SDSS-V's success rule), ``max_images`` (2: one
correction), ``gain`` (1), ``clip_deg`` (15, per arm), ``dead_band_um`` (5),
``remove_turbulence`` (true: the smooth field seen on the fiducials is subtracted).

Subscribes ROBOT_MOVES (an unfold starts a configuration -- its end pose is what is expected, its
reached robots are the assigned ones; a correction updates what was commanded; a fold ends it) and
FVC_CENTROIDS. An image of the end of the configuration's last move is fitted and answered on
FVC_MEASURED (per robot) and FVC_FIT (the fit, RMS / p90 of the assigned robots, and the action:
done, correct, gave up, failed), stamped with the image; the robot node moves the correction.
An image of another move, or after the loop finished, is ignored with a WARN naming why.
"""

import numpy as np

from fps_msgs_py.diagnostics import Level
from fps_msgs_py.topics import FVC_CENTROIDS, FVC_FIT, FVC_MEASURED, ROBOT_MOVES

from ..errors import FPSError
from ._ros import FPSNode, finite, header_ns, non_negative, positive, run
from .fvcloop import ACTION_NAMES, FVC_FAILED, FVC_GAVE_UP, FVCLoop

LOOP_PARAMETERS = ("target_p90_um", "max_images", "gain", "clip_deg", "dead_band_um", "remove_turbulence")


class FVCNode(FPSNode):
    def __init__(self, **kwargs):
        super().__init__("fvc", **kwargs)
        self.inst = self.declare_instrument()
        self.declare("pixel_scale", 0.12, positive, "designed FVC scale, mm/px")
        self.declare("rotation", 0.5, finite, "designed rotation of the wok axes from the pixel axes, deg")
        self.declare("centre_x", 3000.0, finite, "designed pixel column of the wok centre")
        self.declare("centre_y", 3000.0, finite, "designed pixel row of the wok centre")
        self.declare("reflect", False, lambda v: isinstance(v, bool), "image mirrored")
        self.declare("target_p90_um", 30.0, lambda v: positive(v) and v < 1000, "goal: 90th percentile offset, um")
        self.declare("max_images", 2, lambda v: isinstance(v, int) and 1 <= v <= 10, "images per configuration")
        self.declare("gain", 1.0, lambda v: positive(v) and v <= 2, "correction gain")
        self.declare("clip_deg", 15.0, lambda v: positive(v) and v <= 90, "largest correction per arm, deg")
        self.declare("dead_band_um", 5.0, lambda v: non_negative(v) and v < 1000, "robots this close are not moved, um")
        self.declare("remove_turbulence", True, lambda v: isinstance(v, bool), "subtract the fiducials' turbulence")
        self.loop = FVCLoop(self.inst, self._guess(), **{k: self.param(k) for k in LOOP_PARAMETERS})
        self.add_post_set_parameters_callback(self._after_set)
        self.measured_pub = self.create_publisher(FVC_MEASURED.msg_type, FVC_MEASURED.name, FVC_MEASURED.publisher_qos)
        self.fit_pub = self.create_publisher(FVC_FIT.msg_type, FVC_FIT.name, FVC_FIT.publisher_qos)
        self.create_subscription(ROBOT_MOVES.msg_type, ROBOT_MOVES.name, self.on_moves, ROBOT_MOVES.queued_qos)
        self.create_subscription(FVC_CENTROIDS.msg_type, FVC_CENTROIDS.name, self.on_centroids,
                                 FVC_CENTROIDS.queued_qos)

    def _guess(self):
        from ..fvc import FVCTransform

        p = self.param
        return FVCTransform.from_camera(scale=p("pixel_scale"), rotation=p("rotation"),
                                        centre=(p("centre_x"), p("centre_y")), reflect=p("reflect"))

    def _after_set(self, params):
        for k in LOOP_PARAMETERS:
            setattr(self.loop, k, type(getattr(self.loop, k))(self.param(k)))
        self.loop.guess = self._guess()

    def on_moves(self, msg):
        rows = self.decode(ROBOT_MOVES, msg, "bad_moves", "robot moves")
        if rows is None:
            return
        try:
            what = self.loop.on_move(rows, header_ns(msg))
        except FPSError as exc:
            self.problem("bad_moves", f"ignored robot moves: {exc}")
            return
        if what:
            self.get_logger().info(f"FVC: {what}")

    def on_centroids(self, msg):
        rows = self.decode(FVC_CENTROIDS, msg, "bad_centroids", "FVC centroids")
        if rows is None:
            return
        t = header_ns(msg)
        move = int(rows["move_stamp_ns"][0]) if len(rows) else -1
        why = self.loop.expects(move)
        if why is not None:
            self.problem("unexpected_image", f"FVC image stamped {t} ns not measured: {why}", stamp_ns=t)
            return
        self.resolve("unexpected_image")
        try:
            measured, fit = self.loop.image(np.stack([rows["x_pix"], rows["y_pix"]], -1))
        except FPSError as exc:
            self.problem("fvc_fit", f"FVC image stamped {t} ns: {exc}", Level.ERROR, stamp_ns=t)
            return
        why = fit.pop("why")
        if measured is not None:
            self.measured_pub.publish(FVC_MEASURED.to_msg(measured, t))
        self.fit_pub.publish(FVC_FIT.to_msg({k: [v] for k, v in fit.items()}, t))
        line = (f"FVC image {fit['iteration']} of design {fit['design_id']}: {ACTION_NAMES[fit['action']]}; "
                f"assigned RMS {fit['rms_um']:.1f} um, p90 {fit['p90_um']:.1f} um, fiducials {fit['fiducial_rms_um']:.2f} "
                f"um RMS, {fit['n_dark']} dark, {fit['n_corrected']} to correct ({fit['compute_s'] * 1e3:.0f} ms)")
        if fit["action"] == FVC_FAILED:
            self.problem("fvc_fit", f"{line}: {why}", Level.ERROR, stamp_ns=t)
        elif fit["action"] == FVC_GAVE_UP:
            self.problem("fvc_fit", f"{line}: the goal p90 <= {self.loop.target_p90_um:g} um was not met",
                         Level.WARN, stamp_ns=t)
        else:
            self.resolve("fvc_fit")
            self.get_logger().info(line)


def main(args=None):
    run(FVCNode, args)


if __name__ == "__main__":
    main()
