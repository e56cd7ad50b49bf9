<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile for the processes that publish raw camera frames (camera_sim,
  camera_node, bag_player): weld_supervisor.graph gives it to them through
  FASTRTPS_DEFAULT_PROFILES_FILE unless the user set that variable.

  Why: a 1280x1024 mono8 frame is 1.3 MB, larger than Fast DDS's default 512 KB shared-memory
  segment, so every frame went over UDP loopback in ~20 fragments and, best effort, about 40 %
  of the 30 fps frames were lost on a quiet host (377 of 600 arrived; 599 with this profile).
  An 8 MB segment (six frames in flight) carries them through shared memory. Only the writer's segment matters:
  readers (seam_detector, ros2 topic echo/hz) keep the default profile and still receive them.
  The transports are the default ones (shared memory, then UDPv4), only the segment is larger.
  It announces itself for its first 6 s as fastdds_stack.xml does (that file says why).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>weld_camera_shm</transport_id>
      <type>SHM</type>
      <segment_size>8388608</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>weld_camera_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="weld_camera_publisher" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>weld_camera_shm</transport_id>
        <transport_id>weld_camera_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>30</count>
            <period><nanosec>200000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
