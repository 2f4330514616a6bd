"""The wok picture is right, not just present: arm tips where the library puts the fibres,
unreachable / collision / out-of-field targets drawn with their own markers, GFA chips to scale."""

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from fps_coords import Instrument  # noqa: E402
from fps_coords.collision import GFA_CHIP_HALF_WIDTH  # noqa: E402
from fps_coords.config import config_dir  # noqa: E402
from fps_coords.plot.scene import (ROBOT_COLLISION, ROBOT_UNASSIGNED, TARGET_OUT_OF_FIELD,  # noqa: E402
                                   TARGET_UNREACHABLE, robot_geometry, scene_from_design, scene_from_rows)
from fps_coords.plot.wok import ROBOT_COLOURS, draw_wok, find_artist, save  # noqa: E402
from fps_msgs_py.flags import FiberType, RobotFlags, WokTargetFlags  # noqa: E402

DESIGN = str(config_dir() / "examples" / "apo_example.yaml")


@pytest.fixture(scope="module")
def inst():
    return Instrument("APO")


def _status(inst, n=6, seed=3):
    """Six robots at seeded random commanded angles, mixed fibres and states."""
    rng = np.random.default_rng(seed)
    pid = inst.robots.positioner_id[rng.choice(len(inst.robots), n, replace=False)]
    apogee_ok = inst.robots.has_apogee[inst.robots.index(pid)]
    fiber = np.where(apogee_ok, int(FiberType.APOGEE), int(FiberType.BOSS)).astype(np.uint8)
    flags = np.zeros(n, np.uint32)
    flags[1] = int(RobotFlags.UNASSIGNED_PARKED)
    flags[2] = int(RobotFlags.COLLISION_FALLBACK)
    flags[3] = int(RobotFlags.UNREACHABLE)
    return dict(field_id=np.full(n, 7, np.int32), positioner_id=pid.astype(np.int32),
                alpha=rng.uniform(0, 360, n), beta=rng.uniform(5, 175, n),
                catalog_id=np.arange(100, 100 + n, dtype=np.int64), fiber_type=fiber, flags=flags)


def _wok_for(inst, status):
    """Targets: one per robot at its fibre; robot 3's target flagged out of reach, robot 4's out of field."""
    g = robot_geometry(inst, status["alpha"], status["beta"], status["fiber_type"], robots=status["positioner_id"])
    n = len(status["positioner_id"])
    flags = np.zeros(n, np.uint32)
    flags[4] = int(WokTargetFlags.OUTSIDE_FIELD_MODEL)
    return dict(field_id=status["field_id"], catalog_id=status["catalog_id"], positioner_id=status["positioner_id"],
                fiber_type=status["fiber_type"], priority=np.zeros(n, np.int32), x_wok=g.fibre[:, 0] + 0.0,
                y_wok=g.fibre[:, 1] + 0.0, z_wok=np.zeros(n), flags=flags)


def test_arm_tips_are_the_library_fibre_positions(inst):
    status = _status(inst)
    scene = scene_from_rows(inst, status, _wok_for(inst, status))
    fig = draw_wok(scene)
    beta = find_artist(fig, "beta_arms").get_segments()
    alpha = find_artist(fig, "alpha_arms").get_segments()
    assert len(beta) == len(alpha) == len(status["positioner_id"])
    for k, pid in enumerate(status["positioner_id"]):
        fib = {0: "boss", 1: "apogee"}[int(status["fiber_type"][k])]
        x, y, _ = inst.convert(status["alpha"][k], status["beta"][k], from_frame="positioner", to_frame="wok",
                               robot=int(pid), fiber=fib)
        np.testing.assert_allclose(beta[k][-1], [x, y], atol=1e-9, rtol=0)
        # alpha arm from the alpha axis (tangent origin) to the beta axis; beta arm starts there
        ax, ay, _ = inst.convert(0.0, 0.0, from_frame="tangent", to_frame="wok", robot=int(pid))
        np.testing.assert_allclose(alpha[k][0], [ax, ay], atol=1e-9, rtol=0)
        np.testing.assert_allclose(alpha[k][1], beta[k][0], atol=0, rtol=0)
        i = inst.robots.index(int(pid))
        assert np.hypot(*(alpha[k][1] - alpha[k][0])) == pytest.approx(inst.robots.alpha_length[i], abs=1e-6)
        # the fibre lies in its patrol annulus, drawn with the robot's own radii
        r = np.hypot(*(beta[k][-1] - alpha[k][0]))
        assert scene.robots.r_inner[k] - 1e-9 <= r <= scene.robots.r_outer[k] + 1e-9
    fibres = find_artist(fig, "fibres").get_offsets()
    np.testing.assert_allclose(fibres, np.array([b[-1] for b in beta]), atol=1e-12)


def test_the_wrong_fibre_would_fail(inst):
    """The check above can fail: a BOSS fibre is not where the APOGEE one is (> 0.5 mm apart)."""
    status = _status(inst)
    k = int(np.flatnonzero(status["fiber_type"] == int(FiberType.APOGEE))[0])
    g_boss = robot_geometry(inst, status["alpha"][k], status["beta"][k], "boss", robots=[status["positioner_id"][k]])
    scene = scene_from_rows(inst, status, None)
    assert np.hypot(*(scene.robots.fibre[k] - g_boss.fibre[0])) > 0.5


def test_states_are_marked(inst):
    status = _status(inst)
    scene = scene_from_rows(inst, status, _wok_for(inst, status))
    fig = draw_wok(scene)
    unreach = find_artist(fig, "targets_unreachable")
    assert unreach is not None and unreach.get_label().startswith("unreachable target")
    np.testing.assert_allclose(unreach.get_offsets(), scene.target_xy[[3]])
    assert scene.target_state[3] == TARGET_UNREACHABLE
    out = find_artist(fig, "targets_out_of_field")
    np.testing.assert_allclose(out.get_offsets(), scene.target_xy[[4]])
    assert scene.target_state[4] == TARGET_OUT_OF_FIELD
    lost = find_artist(fig, "targets_collision")
    np.testing.assert_allclose(lost.get_offsets(), scene.target_xy[[2]])
    folded = find_artist(fig, "robots_collision")
    np.testing.assert_allclose(folded.get_offsets(), scene.robots.alpha_axis[[2]])
    # the markers differ: unreachable is an x, out of field a diamond
    paths = {gid: find_artist(fig, gid).get_paths()[0] for gid in ("targets_unreachable", "targets_out_of_field")}
    assert not np.array_equal(paths["targets_unreachable"].vertices, paths["targets_out_of_field"].vertices)
    # unassigned robots are greyed, collision losers red
    colours = find_artist(fig, "alpha_arms").get_colors()
    import matplotlib.colors as mc

    assert np.allclose(colours[1], mc.to_rgba(ROBOT_COLOURS[ROBOT_UNASSIGNED]))
    assert np.allclose(colours[2], mc.to_rgba(ROBOT_COLOURS[ROBOT_COLLISION]))
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any(t.startswith("unreachable target (1)") for t in labels)
    assert any(t.startswith("robot unassigned (parked) (1)") for t in labels)


def test_gfa_chips_and_fiducials(inst):
    scene = scene_from_rows(inst, _status(inst), None)
    fig = draw_wok(scene)
    for k, gid in enumerate(inst.gfas.gfa_id):
        line = find_artist(fig, f"gfa_{int(gid)}")
        xy = np.stack(line.get_data(), -1)
        side = np.hypot(*(xy[1] - xy[0]))
        assert side == pytest.approx(2 * GFA_CHIP_HALF_WIDTH, abs=1e-9) and side == pytest.approx(27.648, abs=1e-9)
        np.testing.assert_allclose(xy[:4].mean(0), inst.gfas.origin[k], atol=1e-9)
        # the edge runs along the chip's row direction
        np.testing.assert_allclose((xy[1] - xy[0]) / side, inst.gfas.x_hat[k], atol=1e-9)
    np.testing.assert_allclose(find_artist(fig, "fiducials").get_offsets(), inst.fiducials.xy)
    ax = fig.axes[0]
    assert "+x" in ax.get_xlabel() and "mm" in ax.get_xlabel() and "+y" in ax.get_ylabel()
    assert ax.get_aspect() == 1.0


def test_from_design_and_time(inst, tmp_path):
    scene = scene_from_design(DESIGN, "2026-12-14T04:00:00", instrument=inst)
    assert len(scene.robots.positioner_id) == len(inst.robots)
    c = scene.counts()
    assert c["robots_ok"] + c["robots_unassigned"] + c["robots_unreachable"] + c["robots_collision"] == 500
    assert c["targets_ok"] > 450
    assert scene.guide_expected is not None and len(scene.guide_expected) > 20
    # every reached target is where its robot's fibre is (inverse then forward kinematics)
    reached = scene.target_state == "ok"
    rows = {int(p): k for k, p in enumerate(scene.robots.positioner_id)}
    k = np.array([rows[int(p)] for p in scene.target_positioner[reached]])
    np.testing.assert_allclose(scene.robots.fibre[k], scene.target_xy[reached], atol=1e-6)
    fig = draw_wok(scene)
    title = fig.axes[0].get_title()
    assert "PA 12.000" in title and "field 1" in title and "2026-12-14T04:00:00" in title
    for ext in ("png", "svg"):
        save(fig if ext == "png" else draw_wok(scene), tmp_path / f"wok.{ext}")
        assert (tmp_path / f"wok.{ext}").stat().st_size > 10_000
    assert (tmp_path / "wok.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in (tmp_path / "wok.svg").read_bytes()[:2000]
