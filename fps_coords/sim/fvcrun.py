"""One configuration through the FVC loop as the nodes run it, without ROS: the robot node's
:class:`fps_coords.nodes.logic.MoveLogic` plans the unfold, the simulated FPS
(:class:`fps_coords.sim.fps.SimulatedFPS`) executes it with its blind-move error, the simulated
FVC (:class:`fps_coords.sim.fvc.SimulatedFVC`) images the fibres, the FVC node's
:class:`fps_coords.nodes.fvcloop.FVCLoop` fits and corrects, MoveLogic plans the correction, the
FPS executes it, and so on until the loop is done -- with the truth at every image. Plain numpy
(tests/test_fvc_loop.py, bench/bench_fvc_loop.py).

Units: um for offsets, deg for angles, ns for stamps.
"""

import numpy as np

from ..nodes.fvcloop import FVC_CORRECT, FVCLoop
from ..nodes.logic import MoveLogic
from ..paths import PathStatus
from .fps import SimulatedFPS
from .fvc import SimulatedFVC

NS = 1_000_000_000
T0 = 1_797_219_000_000_000_000  # 2026-12-14T03:30:00 UTC


def records(moves, plan, stamp_ns, field_id=9, design_id=5, config_stamp_ns=None):
    """ROBOT_MOVES rows (a structured array) of ``plan``, as the robot node publishes them."""
    rows = moves.records(plan, field_id, design_id, stamp_ns if config_stamp_ns is None else config_stamp_ns)
    out = np.empty(len(rows["positioner_id"]), [(k, np.asarray(v).dtype) for k, v in rows.items()])
    for k, v in rows.items():
        out[k] = v
    return out


def metrology_xy(inst, alpha, beta):
    """(N, 2) wok mm of every robot's metrology fibre at (alpha, beta) deg."""
    x, y, _ = inst.convert(alpha, beta, from_frame="positioner", to_frame="wok",
                           robot=np.asarray(inst.robots.positioner_id), fiber="metrology")
    return np.stack([x, y], -1)


class ConfigurationRun:
    """A configuration: ``alpha``, ``beta`` (N,) deg and ``assigned`` (N,) bool (a design; the
    unassigned robots at the fold), on ``inst`` with the collision ``model``; ``seed`` seeds the
    FPS and the FVC; ``turbulence_um``, ``dark`` (N,) bool (robots always dark) for the camera;
    ``loop`` keywords for :class:`FVCLoop`. The unfold is planned and executed at construction."""

    def __init__(self, inst, model, alpha, beta, assigned, *, seed=0, turbulence_um=0.0, dark=None, **loop):
        self.inst, self.model = inst, model
        n = len(alpha)
        self.status = dict(positioner_id=np.asarray(inst.robots.positioner_id, np.int32), alpha=alpha, beta=beta,
                           flags=np.where(assigned, 0, 1).astype(np.uint32),
                           catalog_id=np.where(assigned, 7, -1).astype(np.int64), design_id=np.full(n, 5, np.int32),
                           field_id=np.full(n, 9, np.int32))
        self.moves = MoveLogic(model)
        self.fps = SimulatedFPS(inst, model=model, seed=seed)
        self.camera = SimulatedFVC(seed=seed, turbulence_um=turbulence_um)
        self.loop = FVCLoop(inst, self.camera.nominal, **loop)
        self.dark = dark
        self.t = T0
        self.images = 0
        plan = self.moves.unfold(self.status)
        if not plan.clean:
            raise AssertionError("the unfold is not collision-free")
        self.unfold = plan
        self.execute(plan)
        self.loop.on_move(records(self.moves, plan, T0), T0)
        self.expected = metrology_xy(inst, plan.alpha[-1], plan.beta[-1])
        self.assigned = np.asarray(plan.status) == PathStatus.REACHED

    def execute(self, plan):
        ok, why = self.fps.execute(self.t, self.moves.positioner_id, plan.time, plan.alpha, plan.beta)
        if not ok:
            raise AssertionError(f"the simulated FPS refused the move: {why}")
        self.t += int(round(plan.duration * NS)) + NS

    def true_offsets_um(self):
        """(N,) um: each metrology fibre's true distance from its expected position now."""
        a, b = self.fps.angles_at(self.t)
        return np.hypot(*(metrology_xy(self.inst, a, b) - self.expected).T) * 1e3

    def image(self):
        """The next FVC image, measured: ``(measured, fit)`` of :meth:`FVCLoop.image`."""
        a, b = self.fps.angles_at(self.t)
        img = self.camera.image(self.inst.fiducials.xy, metrology_xy(self.inst, a, b), seed=self.images, dark=self.dark)
        self.images += 1
        return self.loop.image(img.centroids)

    def correct(self, measured):
        """Plan and execute the correction ``measured`` asks for; returns the plan."""
        stamp = self.t
        plan = self.moves.correct(measured["commanded_alpha"], measured["commanded_beta"], measured["new_alpha"],
                                  measured["new_beta"])
        if not plan.clean:
            raise AssertionError("the correction is not collision-free")
        self.execute(plan)
        self.loop.on_move(records(self.moves, plan, stamp, config_stamp_ns=T0), stamp)
        return plan

    def run(self):
        """The whole loop. Returns a list per image of ``dict(fit=..., measured=..., true_um=(N,))``:
        the truth (true offsets, um) at the time of each image."""
        out = []
        while True:
            true = self.true_offsets_um()
            measured, fit = self.image()
            out.append(dict(fit=fit, measured=measured, true_um=true))
            if fit["action"] != FVC_CORRECT:
                return out
            self.correct(measured)
