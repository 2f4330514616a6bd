"""fps_coords.sim loads night plans without ROS: a subprocess where importing rclpy fails (a
meta-path finder refuses it) imports fps_coords.sim and loads every plan of config/plans/."""

import glob
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PLANS = sorted(glob.glob(os.path.join(ROOT, "config", "plans", "*.yaml")))

BLOCKED = r"""
import importlib.abc, json, sys

class NoROS(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("rclpy", "rosidl_runtime_py", "std_msgs", "builtin_interfaces", "sensor_msgs"):
            raise ImportError(f"blocked for this test: {name}")
        return None

sys.meta_path.insert(0, NoROS())
try:
    import rclpy  # noqa: F401
    raise SystemExit("the block did not work: rclpy imported")
except ImportError:
    pass
import fps_coords.sim as sim
from fps_coords.sim.summary import CONVERGED_PPM, converged_after  # noqa: F401

out = []
for path in sys.argv[1:]:
    plan = sim.load_plan(path)
    out.append([path, plan.name, len(plan.fields)])
ros = sorted(m for m in sys.modules if m.split(".")[0] in ("rclpy", "std_msgs", "builtin_interfaces"))
print(json.dumps(dict(plans=out, ros=ros)))
"""


def test_plans_load_with_rclpy_blocked():
    assert len(PLANS) >= 3
    r = subprocess.run([sys.executable, "-c", BLOCKED, *PLANS], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["ros"] == []
    assert [p for p, _, _ in res["plans"]] == PLANS
    assert all(n_fields > 0 for _, _, n_fields in res["plans"])
