# rosdep keys of fps_coords that ros/rosdistro does not define (checked against rosdep/python.yaml
# of ros/rosdistro). Each installs the PyPI package with pip, the same one setup.py's install_requires
# names. Every other key in package.xml is a rosdistro key.
#
# Add this file to rosdep's sources once per machine (see README, "colcon workspace"):
#   echo "yaml file://$PWD/rosdep/fps_coords.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-fps-coords.list
#   rosdep update
# The keys follow rosdistro's naming of pip-backed keys (python3-<name>-pip).
# pyerfa (import erfa): the ERFA routines behind fps_coords.sky / fps_coords.times
python3-pyerfa-pip:
  debian:
    pip:
      packages: [pyerfa]
  fedora:
    pip:
      packages: [pyerfa]
  osx:
    pip:
      packages: [pyerfa]
  rhel:
    pip:
      packages: [pyerfa]
  ubuntu:
    pip:
      packages: [pyerfa]
# astropy-iers-data: the IERS tables read by fps_coords.iers (no astropy needed)
python3-astropy-iers-data-pip:
  debian:
    pip:
      packages: [astropy-iers-data]
  fedora:
    pip:
      packages: [astropy-iers-data]
  osx:
    pip:
      packages: [astropy-iers-data]
  rhel:
    pip:
      packages: [astropy-iers-data]
  ubuntu:
    pip:
      packages: [astropy-iers-data]
# mcap: the MCAP reader/writer of fps_coords.log (fps-record, fps-replay, fps-log)
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  fedora:
    pip:
      packages: [mcap]
  osx:
    pip:
      packages: [mcap]
  rhel:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
