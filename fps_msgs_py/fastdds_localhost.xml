<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS (2.14) participant defaults for fps_coords.

  Loaded through FASTRTPS_DEFAULT_PROFILES_FILE, which
  fps_msgs_py.env.configure_ros_environment() points here unless the user set it.

  Why: with Fast DDS's default discovery a late-joining subscriber waits for the next
  periodic participant announcement, up to ~2.6 s on our machines. Twenty initial
  announcements 50 ms apart and a 100 ms lease announcement bring that to a median of
  ~0.1 s and a maximum of ~0.5 s (measured, see shared/notes/ros2-on-pip.md section 1).
  Nothing here widens discovery: the range stays whatever ROS_AUTOMATIC_DISCOVERY_RANGE
  says (LOCALHOST by default in this project).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="fps_fast_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>20</count>
            <period><sec>0</sec><nanosec>50000000</nanosec></period>
          </initialAnnouncements>
          <leaseAnnouncement><sec>0</sec><nanosec>100000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
