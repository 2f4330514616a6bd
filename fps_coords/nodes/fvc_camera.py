"""Simulated Fibre Viewing Camera node: at the end of every unfold and correction move, one
image of the back-lit fiducials and metrology fibres where they truly are
(:class:`fps_coords.sim.fvc.SimulatedFVC`: camera similarity with scale and rotation errors, a
static Zhao-Burge distortion, a flexure shift per image, 3 um centroid noise, dark fibres,
spurious spots, optional dome turbulence).

Parameters: ``site``; ``seed`` (each image is seeded by (seed, its stamp): a rerun is identical);
``pixel_scale`` (mm/px, 0.12), ``rotation`` (deg, 0.5), ``centre_x`` / ``centre_y`` (px, 3000),
``reflect`` -- the camera as designed (give the FVC node the same); ``scale_error`` (0.002),
``rotation_error`` (deg, 0.1) -- how the real camera differs; ``flexure_mm`` (RMS per axis, 0.3);
``centroid_noise_um`` (2-D RMS at the wok, 3); ``dark_fraction`` (of the metrology fibres per
image, 0.01); ``dark_ids`` (robots whose fibre is always dark; 0 = none); ``n_spurious`` (3);
``turbulence_um`` (2-D RMS, 0 = off) and ``turbulence_length`` (mm, 100).

Subscribes ROBOT_MOVES (the kind and lineage of each move) and SIM_FIBRES (the true angles at the
end of a move, from the simulated positioners). Publishes FVC_CENTROIDS (what a detector sees:
pixel positions and fluxes, shuffled) and SIM_FVC (the truth of every spot, dark ones included),
both stamped with the end of the move imaged.
"""

import numpy as np

from fps_msgs_py.flags import MoveKind
from fps_msgs_py.topics import FVC_CENTROIDS, ROBOT_MOVES, SIM_FIBRES, SIM_FVC

from ..errors import FPSError
from ._ros import FPSNode, finite, header_ns, non_negative, positive, run

#: Fluxes (ADU) of a fiducial, a metrology fibre and a spurious spot (the detector sees them all).
FLUX = (60000.0, 30000.0, 8000.0)


class FVCCameraNode(FPSNode):
    def __init__(self, **kwargs):
        super().__init__("fvc_camera", **kwargs)
        self.inst = self.declare_instrument()
        self.declare("seed", 0, lambda v: isinstance(v, int) and v >= 0, "image seed", read_only=True)
        self.declare("pixel_scale", 0.12, positive, "designed scale, mm/px", read_only=True)
        self.declare("rotation", 0.5, finite, "designed rotation of the wok axes from the pixel axes, deg", read_only=True)
        self.declare("centre_x", 3000.0, finite, "pixel column of the wok centre", read_only=True)
        self.declare("centre_y", 3000.0, finite, "pixel row of the wok centre", read_only=True)
        self.declare("reflect", False, lambda v: isinstance(v, bool), "image mirrored", read_only=True)
        self.declare("scale_error", 2e-3, lambda v: finite(v) and abs(v) < 0.05, "true scale error", read_only=True)
        self.declare("rotation_error", 0.1, lambda v: finite(v) and abs(v) < 5, "true rotation error, deg",
                     read_only=True)
        self.declare("flexure_mm", 0.3, lambda v: non_negative(v) and v < 5, "flexure shift per image, mm RMS",
                     read_only=True)
        self.declare("centroid_noise_um", 3.0, lambda v: non_negative(v) and v < 100, "centroid noise, um 2-D RMS",
                     read_only=True)
        self.declare("dark_fraction", 0.01, lambda v: non_negative(v) and v <= 1, "fibres dark per image",
                     read_only=True)
        self.declare("dark_ids", [0], lambda v: all(isinstance(x, int) and x >= 0 for x in v),
                     "robots whose metrology fibre is always dark (0 = none)", read_only=True)
        self.declare("n_spurious", 3, lambda v: isinstance(v, int) and 0 <= v <= 100, "spurious spots per image",
                     read_only=True)
        self.declare("turbulence_um", 0.0, lambda v: non_negative(v) and v < 100, "dome turbulence, um 2-D RMS",
                     read_only=True)
        self.declare("turbulence_length", 100.0, lambda v: positive(v), "turbulence correlation length, mm",
                     read_only=True)
        from ..sim.fvc import SimulatedFVC

        p = self.param
        try:
            self.camera = SimulatedFVC(
                seed=p("seed"), pixel_scale=p("pixel_scale"), rotation=p("rotation"),
                centre=(p("centre_x"), p("centre_y")), reflect=p("reflect"), scale_error=p("scale_error"),
                rotation_error=p("rotation_error"), flexure_mm=p("flexure_mm"),
                centroid_noise_um=p("centroid_noise_um"), dark_fraction=p("dark_fraction"),
                n_spurious=p("n_spurious"), turbulence_um=p("turbulence_um"),
                turbulence_length=p("turbulence_length"))
        except FPSError as exc:
            raise ValueError(f"fvc_camera: {exc}") from None
        self.positioner_id = np.asarray(self.inst.robots.positioner_id, np.int64)
        dark = {int(d) for d in p("dark_ids") if int(d) != 0}
        unknown = sorted(dark - set(self.positioner_id.tolist()))
        if unknown:
            raise ValueError(f"fvc_camera: parameter dark_ids: {unknown} are not robots of this wok")
        self.dark = np.isin(self.positioner_id, sorted(dark))
        self.moves = {}  # move stamp -> lineage dict (unfold and correction moves)
        self.pending = {}  # move stamp -> (end stamp, alpha, beta): ended before its record arrived
        self.imaged = set()
        self.iterations = {}  # config stamp -> images taken
        self.pub = self.create_publisher(FVC_CENTROIDS.msg_type, FVC_CENTROIDS.name, FVC_CENTROIDS.publisher_qos)
        self.truth_pub = self.create_publisher(SIM_FVC.msg_type, SIM_FVC.name, SIM_FVC.publisher_qos)
        self.create_subscription(ROBOT_MOVES.msg_type, ROBOT_MOVES.name, self.on_moves, ROBOT_MOVES.queued_qos)
        self.create_subscription(SIM_FIBRES.msg_type, SIM_FIBRES.name, self.on_fibres, SIM_FIBRES.queued_qos)

    def on_moves(self, msg):
        rows = self.decode(ROBOT_MOVES, msg, "bad_moves", "robot moves")
        if rows is None or not len(rows):
            return
        t = header_ns(msg)
        self.moves[t] = dict(kind=int(rows["unfold"][0]), field_id=int(rows["field_id"][0]),
                             design_id=int(rows["design_id"][0]), config_stamp_ns=int(rows["config_stamp_ns"][0]),
                             move_stamp_ns=t)
        if t in self.pending:
            self.maybe_expose(t, *self.pending.pop(t))

    def on_fibres(self, msg):
        rows = self.decode(SIM_FIBRES, msg, "bad_fibres", "fibres")
        if rows is None or not len(rows) or rows["moving"].any():
            return
        move = int(rows["move_stamp_ns"][0])
        if move == 0 or move in self.imaged:
            return
        ids = np.asarray(rows["positioner_id"], np.int64)
        if not np.array_equal(ids, self.positioner_id):
            self.problem("bad_fibres", "fibres are not the wok's robots in RobotTable order: not imaged")
            return
        if move not in self.moves:  # its record is still on its way
            self.pending[move] = (header_ns(msg), rows["alpha"].copy(), rows["beta"].copy())
            for old in sorted(self.pending)[:-10]:
                del self.pending[old]
            return
        self.maybe_expose(move, header_ns(msg), rows["alpha"], rows["beta"])

    def maybe_expose(self, move, t, alpha, beta):
        """One image of the robots at (alpha, beta) (true, deg) at the end (``t`` ns) of ``move``,
        if it is an unfold or a correction (a fold is not imaged)."""
        self.imaged.add(move)
        lin = dict(self.moves[move])
        if lin.pop("kind") not in (MoveKind.UNFOLD, MoveKind.CORRECTION):
            return
        k = self.iterations.get(lin["config_stamp_ns"], 0)
        self.iterations[lin["config_stamp_ns"]] = k + 1
        lin["iteration"] = k
        x, y, ok = self.inst.convert(alpha, beta, from_frame="positioner", to_frame="wok", robot=self.positioner_id,
                                     fiber="metrology")
        met = np.stack([np.where(ok, x, np.nan), np.where(ok, y, np.nan)], -1)
        fid = np.asarray(self.inst.fiducials.xy, float)
        img = self.camera.image(fid, met, seed=t & 0x7FFF_FFFF_FFFF_FFFF, dark=self.dark)
        rng = np.random.default_rng([self.camera.seed, t & 0x7FFF_FFFF_FFFF_FFFF, 1])
        flux = np.asarray(FLUX)[img.kind] * rng.lognormal(0.0, 0.1, len(img.kind))
        nc = len(img.centroids)
        self.pub.publish(FVC_CENTROIDS.to_msg(dict(
            x_pix=img.centroids[:, 0], y_pix=img.centroids[:, 1], flux=flux,
            **{c: np.full(nc, v) for c, v in lin.items()}), t))
        # the truth: every fiducial and fibre (dark ones too) and the spurious spots
        nf, nr = len(fid), len(met)
        kind = np.concatenate([np.zeros(nf, int), np.ones(nr, int)])
        source = np.concatenate([np.arange(nf), self.positioner_id])
        true = np.concatenate([fid, met])
        cen = np.full(nf + nr, -1)
        rows = np.where(img.kind < 2, np.where(img.kind == 0, img.source, nf + img.source), -1)
        cen[rows[rows >= 0]] = np.flatnonzero(rows >= 0)
        spur = np.flatnonzero(img.kind == 2)
        kind = np.concatenate([kind, np.full(len(spur), 2)])
        source = np.concatenate([source, np.full(len(spur), -1)])
        true = np.concatenate([true, img.true_xy[spur]])
        cen = np.concatenate([cen, spur])
        tx, ty = img.turbulence_at(true[:, 0], true[:, 1])
        n = len(kind)
        self.truth_pub.publish(SIM_FVC.to_msg(dict(
            kind=kind.astype(np.uint8), source_id=source.astype(np.int32), x_wok=true[:, 0], y_wok=true[:, 1],
            centroid=cen.astype(np.int32), turbulence_x_um=np.nan_to_num(tx) * 1e3,
            turbulence_y_um=np.nan_to_num(ty) * 1e3, shift_x=np.full(n, img.shift[0]), shift_y=np.full(n, img.shift[1]),
            **{c: np.full(n, v) for c, v in lin.items()}), t))
        self.get_logger().info(f"FVC image {k} of design {lin['design_id']} at {t} ns: {nc} spots")


def main(args=None):
    run(FVCCameraNode, args)


if __name__ == "__main__":
    main()
