"""The colcon / rosdep face of the package, checked against the files (issue 12, item 1).

No colcon or rosdep here: these tests read package.xml, setup.cfg, setup.py's entry points,
rosdep/fps_coords.yaml and the README's colcon section, and check they say the same thing.
"""

import ast
import configparser
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]

# Keys of package.xml that ros/rosdistro defines, checked by hand against ros/rosdistro at
# 8468e88ccd (2026-08-22): rosdep/python.yaml for the python3-* keys and mcap-ros2-support,
# jazzy/distribution.yaml for the ROS packages. The three pip-backed keys of
# rosdep/fps_coords.yaml are absent from both (python3-pyerfa*, python3-mcap*,
# python3-astropy-iers-data*). A new key in package.xml must be added here after the same check.
# trajectory_msgs and std_srvs (2026-12-22): both in jazzy/distribution.yaml (common_interfaces).
ROSDISTRO_KEYS = {
    "rclpy", "rcl_interfaces", "builtin_interfaces", "rosgraph_msgs", "std_msgs", "sensor_msgs",
    "geometry_msgs", "diagnostic_msgs", "visualization_msgs", "trajectory_msgs", "std_srvs", "domain_coordinator",
    "python3-numpy", "python3-yaml", "python3-matplotlib", "python3-pytest",
    "python3-pytest-xdist", "python3-hypothesis", "mcap-ros2-support",
}


def _package_xml():
    text = (ROOT / "package.xml").read_text(encoding="utf-8")
    return text, ET.fromstring(text.split("?>", 2)[-1])  # drop the two processing instructions


def _depend_keys(root):
    tags = ("depend", "exec_depend", "build_depend", "test_depend", "build_export_depend")
    return {el.text.strip() for tag in tags for el in root.iter(tag)}


def _console_scripts():
    tree = ast.parse((ROOT / "setup.py").read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values):
                if isinstance(k, ast.Constant) and k.value == "console_scripts":
                    return [s.value.split("=")[0].strip() for s in v.elts]
    raise AssertionError("setup.py has no console_scripts")


def _readme_colcon_section():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("### colcon workspace")
    end = text.index("\n### ", start + 1)
    return text[start:end]


def test_package_xml_is_format_3_ament_python_with_the_schema_attribute_spelled_right():
    text, root = _package_xml()
    assert 'schematypens="http://www.w3.org/2001/XMLSchema"' in text
    assert "schematypenamespace" not in text
    assert root.get("format") == "3"
    assert root.findtext("name") == "fps_coords"
    assert root.find("export").findtext("build_type") == "ament_python"


def test_every_package_xml_key_is_a_rosdistro_key_or_defined_in_the_shipped_rosdep_yaml():
    _, root = _package_xml()
    keys = _depend_keys(root)
    ours = yaml.safe_load((ROOT / "rosdep" / "fps_coords.yaml").read_text(encoding="utf-8"))
    unresolved = keys - ROSDISTRO_KEYS - set(ours)
    assert not unresolved, f"package.xml keys no rosdep source defines: {sorted(unresolved)}"
    assert not set(ours) & ROSDISTRO_KEYS, "rosdep/fps_coords.yaml redefines a rosdistro key"
    assert set(ours) <= keys, f"rosdep/fps_coords.yaml keys package.xml does not use: {sorted(set(ours) - keys)}"
    for key, rules in ours.items():
        pkgs = {tuple(r["pip"]["packages"]) for r in rules.values()}
        assert len(pkgs) == 1 and len(next(iter(pkgs))) == 1, (key, pkgs)


def test_the_pip_backed_keys_install_what_setup_py_requires():
    ours = yaml.safe_load((ROOT / "rosdep" / "fps_coords.yaml").read_text(encoding="utf-8"))
    setup_text = (ROOT / "setup.py").read_text(encoding="utf-8")
    for key, rules in ours.items():
        (pkg,) = next(iter(rules.values()))["pip"]["packages"]
        assert re.search(rf'"{re.escape(pkg)}[=>~]', setup_text), f"{key}: {pkg} is not in setup.py"


def test_setup_cfg_puts_scripts_where_ros2_run_looks():
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    assert cfg["develop"]["script_dir"] == "$base/lib/fps_coords"
    assert cfg["install"]["install_scripts"] == "$base/lib/fps_coords"
    # pip must stay a PEP 517 build (scripts in bin/), which pyproject.toml's build-system makes.
    assert "build-backend" in (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    assert (ROOT / "resource" / "fps_coords").is_file()


def test_readme_colcon_section_names_every_executable_key_and_path():
    section = _readme_colcon_section()
    scripts = _console_scripts()
    missing = [s for s in scripts if f"`{s}`" not in section]
    assert not missing, f"README colcon section omits executables: {missing}"
    for exe in re.findall(r"ros2 run fps_coords (\S+)", section):
        assert exe in scripts, f"README runs {exe}, which setup.py does not define"
    _, root = _package_xml()
    for key in _depend_keys(root):
        assert f"`{key}`" in section, f"README colcon section omits key {key}"
    for rel in ("rosdep/fps_coords.yaml", "config/nodes/robot.yaml", "config/plans/short_apo.yaml"):
        assert rel in section and (ROOT / rel).is_file(), rel
