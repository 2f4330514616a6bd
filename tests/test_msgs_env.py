"""ROS environment defaults and the Fast DDS profile (runs without rclpy)."""

import os
import subprocess
import sys
import xml.etree.ElementTree as ET

from fps_msgs_py import env

NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"


def test_defaults_fill_in_only_what_is_unset():
    environ = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    assert env.configure_ros_environment(environ) is environ
    assert environ == {
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
        "FASTRTPS_DEFAULT_PROFILES_FILE": env.FASTDDS_PROFILE_PATH,
    }
    environ = {}
    env.configure_ros_environment(environ)
    assert environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


def test_profile_is_a_well_formed_default_participant_profile():
    assert os.path.isabs(env.FASTDDS_PROFILE_PATH) and os.path.isfile(env.FASTDDS_PROFILE_PATH)
    root = ET.parse(env.FASTDDS_PROFILE_PATH).getroot()
    assert root.tag == NS + "profiles"
    participant = root.find(NS + "participant")
    assert participant.get("is_default_profile") == "true"
    count = participant.find(f"{NS}rtps/{NS}builtin/{NS}discovery_config/{NS}initialAnnouncements/{NS}count")
    assert int(count.text) == 20


def test_the_test_session_environment():
    # Set by tests/conftest.py before any test module was imported (LOCALHOST unless the user chose a range).
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"]
    assert os.path.isfile(os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"])
    assert os.path.isdir(os.environ["ROS_LOG_DIR"])
    try:
        import domain_coordinator  # noqa: F401
    except ModuleNotFoundError:
        return
    assert 1 <= int(os.environ["ROS_DOMAIN_ID"]) <= 232


def test_importing_the_package_does_not_import_ros():
    code = (
        "import sys, fps_msgs_py, fps_msgs_py.env, fps_msgs_py.flags\n"
        "loaded = sorted(m for m in ('rclpy', 'sensor_msgs', 'std_msgs', 'builtin_interfaces') if m in sys.modules)\n"
        "assert not loaded, loaded\n"
        "assert fps_msgs_py.MessageError.__mro__[1] is ValueError\n"
    )
    package_parent = os.path.dirname(os.path.dirname(env.__file__))  # import the same copy as this test
    subprocess.run([sys.executable, "-c", code], check=True, cwd=package_parent, env=dict(os.environ), timeout=60)


def test_network_flag_widens_only_an_unset_range():
    assert env.wants_network(["fps-robot-node", "--network"])
    assert not env.wants_network(["fps-robot-node", "--ros-args", "--network"])  # a ROS argument, not ours
    assert env.wants_network(["fps-robot-node", "--ros-args", "-p", "a:=1", "--", "--network"])
    assert not env.wants_network(["fps-robot-node"]) and not env.wants_network(None)
    assert env.configure_ros_environment({}, network=True, announce=False)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    chosen = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert env.configure_ros_environment(chosen, network=True, announce=False)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


def test_each_process_says_once_which_range_and_profile_it_uses():
    code = ("import os, fps_msgs_py\n"
            "fps_msgs_py.configure_ros_environment()\n"
            "fps_msgs_py.configure_ros_environment(dict(os.environ))\n")
    clean = {k: v for k, v in os.environ.items() if k not in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE",
                                                              "ROS_DOMAIN_ID")}
    package_parent = os.path.dirname(os.path.dirname(env.__file__))
    p = subprocess.run([sys.executable, "-c", code], cwd=package_parent, env=clean, capture_output=True, text=True,
                       timeout=60, check=True)
    lines = p.stderr.splitlines()
    assert len(lines) == 1, lines
    assert "ROS discovery LOCALHOST (fps default" in lines[0], lines
    assert f"Fast DDS profile {env.FASTDDS_PROFILE_PATH} (fps default)" in lines[0], lines
    assert "ROS_DOMAIN_ID 0 (ROS default)" in lines[0], lines
    p = subprocess.run([sys.executable, "-c", code], cwd=package_parent, capture_output=True, text=True, timeout=60,
                       env={**clean, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_DOMAIN_ID": "42"}, check=True)
    assert "ROS discovery SUBNET (from the environment)" in p.stderr and "ROS_DOMAIN_ID 42 (from the environment)" in p.stderr, p.stderr
    assert p.stdout == ""  # stdout stays the tool's own (fps-log ... | head)
