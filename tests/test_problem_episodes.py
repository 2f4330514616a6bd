"""A node logs each new episode of a problem: when it starts, and again when it starts anew after
having cleared -- not only the first one in the node's lifetime, and not once per message while it
lasts (fps_coords.nodes.logic.ProblemEpisodes, used by FPSNode.problem / resolve).

The node test drives a real RobotNode's callback with wok tables of mixed designs (the problem
"mixed_designs", which before this was never cleared, so only its first episode was logged)."""

import numpy as np
import pytest

from fps_coords import Instrument
from fps_coords.nodes.logic import FieldLogic, PointingLogic, ProblemEpisodes, design_columns


def test_episodes_start_once_and_again_after_clearing():
    ep = ProblemEpisodes()
    assert ep.start("a") is True
    assert ep.start("a") is False and ep.start("a") is False  # the same episode: not logged again
    assert ep.start("b") is True  # another problem: its own episode
    assert ep.clear("a") is True
    assert ep.clear("a") is False  # nothing to end
    assert ep.start("a") is True  # a new episode after clearing: logged again
    assert ep.episodes == {"a": 2, "b": 1}
    assert ep.active == {"a", "b"}


class Spy:
    """Stands in for a node's logger; keeps every message by level."""

    def __init__(self):
        self.lines = []

    def _log(level):
        def f(self, msg, *a, **k):
            self.lines.append((level, str(msg)))
            return True
        return f

    warning = warn = _log("warn")
    error = _log("error")
    info = _log("info")
    debug = _log("debug")


@pytest.fixture
def ctx():
    rclpy = pytest.importorskip("rclpy")
    c = rclpy.Context()
    rclpy.init(context=c)
    yield c
    rclpy.try_shutdown(context=c)


def test_robot_node_logs_every_episode_of_mixed_designs(ctx):
    from fps_coords.nodes.design import default_design_file
    from fps_coords.nodes.robot import RobotNode
    from fps_coords.times import jd_to_unix_ns, utc_jd
    from fps_msgs_py.topics import WOK_TARGETS

    inst = Instrument("APO")
    field, targets, _ = design_columns(default_design_file())
    t0 = jd_to_unix_ns(*utc_jd("2026-12-14T04:00:00"))
    s = 10**9

    def wok_msg(k, mixed):
        t = t0 + k * s
        row = PointingLogic("APO").compute(field_id=field["field_id"], ra=field["ra"], dec=field["dec"],
                                           position_angle=field["position_angle"], time_ns=t,
                                           design_id=field["design_id"])
        cols = FieldLogic(inst).compute(targets, row, t)
        if mixed:
            cols = dict(cols)
            cols["design_id"] = np.asarray(cols["design_id"]).copy()
            cols["design_id"][0] += 1
        return WOK_TARGETS.to_msg(cols, t)

    node = RobotNode(context=ctx)
    node._logger = Spy()
    try:
        # two episodes of mixed designs (three bad tables, then two), cleared by a good table between
        sequence = [True, True, True, False, True, True]
        for k, mixed in enumerate(sequence):
            node.on_wok(wok_msg(k, mixed))
        logged = [m for lvl, m in node._logger.lines if "rows of designs" in m and lvl == "error"]
        assert len(logged) == 2, node._logger.lines  # one per episode: not one per message, not one per life
        assert node._episodes.episodes["mixed_designs"] == 2
        node.on_wok(wok_msg(len(sequence), False))
        assert "mixed_designs" not in node._episodes.active
    finally:
        node.destroy_node()
