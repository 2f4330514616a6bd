"""Design node: publishes a design file's field, targets and guide stars, latched.

Parameters: ``design_file`` (path; "" or default: the shipped example ``config/examples/apo_example.yaml``).
Changing ``design_file`` at run time loads and republishes the new design (a file that does not
load is vetoed).
"""

import os

from fps_msgs_py.diagnostics import Level
from fps_msgs_py.topics import DESIGN_FIELD, DESIGN_GUIDE_STARS, DESIGN_TARGETS

from ..config import config_dir
from ..errors import FPSError
from ._ros import FPSNode, run
from .logic import design_columns


def default_design_file():
    return os.path.join(str(config_dir()), "examples", "apo_example.yaml")


def _loadable(path):
    try:
        design_columns(path or default_design_file())
        return True
    except (FPSError, OSError, ValueError):
        return False


class DesignNode(FPSNode):
    def __init__(self, **kwargs):
        super().__init__("design", **kwargs)
        self.declare("design_file", default_design_file(), _loadable, "design YAML file")
        self.field_pub = self.create_publisher(DESIGN_FIELD.msg_type, DESIGN_FIELD.name, DESIGN_FIELD.qos)
        self.targets_pub = self.create_publisher(DESIGN_TARGETS.msg_type, DESIGN_TARGETS.name, DESIGN_TARGETS.qos)
        self.guide_pub = self.create_publisher(DESIGN_GUIDE_STARS.msg_type, DESIGN_GUIDE_STARS.name,
                                               DESIGN_GUIDE_STARS.qos)
        self.add_post_set_parameters_callback(self._after_set)
        self.publish_design(self.param("design_file"))

    def _after_set(self, params):
        for p in params:
            if p.name == "design_file":
                self.publish_design(p.value)

    def publish_design(self, path):
        path = path or default_design_file()
        try:
            field, targets, guide = design_columns(path)
        except (FPSError, OSError, ValueError) as exc:
            self.problem("design_file", f"cannot load design {path!r}: {exc}", Level.ERROR)
            return
        self.resolve("design_file")
        stamp = max(self.now_ns(), 0)
        self.targets_pub.publish(DESIGN_TARGETS.to_msg(targets, stamp))
        self.guide_pub.publish(DESIGN_GUIDE_STARS.to_msg(guide, stamp))
        # The field last: a field change triggers the pointing, whose boresight triggers the rest.
        self.field_pub.publish(DESIGN_FIELD.to_msg({k: [v] for k, v in field.items()}, stamp))
        self.get_logger().info(f"design {path}: field {field['field_id']}, {len(targets['ra'])} targets, "
                               f"{len(guide['ra'])} guide stars")


def main(args=None):
    run(DesignNode, args)


if __name__ == "__main__":
    main()
