"""Test-session set-up shared by the library tests and the ROS tests.

Runs once in the pytest controller and once in every xdist worker, before any
test module is imported (so before any ``rclpy.init()``):

- ROS environment defaults of the project (``fps_msgs_py.env``): discovery stays
  on this machine, fast Fast DDS announcements;
- ``ROS_LOG_DIR`` in a temporary directory (removed at the end), so runs do not
  fill ``~/.ros/log``;
- a ``ROS_DOMAIN_ID`` claimed for this process alone with domain_coordinator,
  so concurrent runs (and the workers of one run) never see each other's topics.
  Skipped where domain_coordinator is not installed (library-only installs,
  where the ROS tests skip anyway) or where the user chose ROS_DOMAIN_ID.

Nothing here imports rclpy: the library tests must run without ROS.

It also holds :func:`require_tool`, the one way a test skips for a missing external tool
(Node.js, npm packages, a headless browser): a skip with the reason on a developer machine, a
failure under ``CI=true`` (where .ci/run installs the tools, so a missing one is a CI problem).
"""

import os
import shutil
import tempfile

import pytest

from fps_msgs_py.env import configure_ros_environment

try:
    import domain_coordinator
except ModuleNotFoundError:
    domain_coordinator = None

_claim = None
_log_dir = None


def require_tool(available, what, how):
    """Skip the calling test when an external tool is missing (``available`` false), naming
    ``what`` is missing and ``how`` to install it; under ``CI=true`` fail instead: CI installs its
    tools (.ci/run), so a test that would skip there is a red run, not a silent green one."""
    if available:
        return
    message = f"{what} missing: {how}"
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true and {message}", pytrace=False)
    pytest.skip(message)


def pytest_configure(config):
    global _claim, _log_dir
    if "ROS_LOG_DIR" not in os.environ:
        _log_dir = tempfile.mkdtemp(prefix="fps-roslog-")
        os.environ["ROS_LOG_DIR"] = _log_dir
    # xdist workers inherit the controller's environment, so a domain the controller claimed
    # (marked by _FPS_DOMAIN_CLAIMED_BY) is not the user's choice: each worker claims its own.
    inherited = os.environ.get("_FPS_DOMAIN_CLAIMED_BY") not in (None, str(os.getpid()))
    if domain_coordinator is not None and ("ROS_DOMAIN_ID" not in os.environ or inherited):
        # Holds TCP port 32768 + id bound until the session ends.
        _claim = domain_coordinator.domain_id()
        os.environ["ROS_DOMAIN_ID"] = str(_claim.__enter__())
        os.environ["_FPS_DOMAIN_CLAIMED_BY"] = str(os.getpid())
    configure_ros_environment()  # after the claim, so the line it prints names the domain in use


def pytest_unconfigure(config):
    global _claim, _log_dir
    if _claim is not None:
        _claim.__exit__(None, None, None)
        _claim = None
    if _log_dir is not None:
        shutil.rmtree(_log_dir, ignore_errors=True)
        _log_dir = None


@pytest.fixture
def cases(request, record_property):
    """Counter of the cases a fuzz property tried: ``cases()`` once per case; the count is printed
    and recorded (``fuzz_cases`` in the JUnit properties) when the test ends."""
    name = request.node.name
    count = [0]

    def tick():
        count[0] += 1

    yield tick
    record_property("fuzz_cases", count[0])
    print(f"\n[fuzz] {name}: {count[0]} cases")
