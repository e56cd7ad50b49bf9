<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile for the entry script and every node it starts but the camera
  publishers (those get fastdds_camera_publisher.xml, which announces the same way):
  weld_supervisor.graph gives it through FASTRTPS_DEFAULT_PROFILES_FILE unless the user set
  that variable or FASTDDS_DEFAULT_PROFILES_FILE.

  Why: a participant announces itself 5 times 0.1 s apart when it starts, then every 3 s. The
  nodes of a run start within about a second of each other, and a node that missed the others'
  first announcements (still importing) was found only at the next 3 s one: in about half the
  runs the detector got its first frame 2.5-3 s after it was up (0.1 s in the others). Two
  processes started 1 s apart: 8 of 18 such delays with the default, 0 of 18 with this.
  Announcing for the first 6 s (30 times, 0.2 s apart) covers a run's start, also on a loaded
  host; afterwards it is the default again, so a later `ros2 topic echo` is found as before.
  Nothing else (transports, QoS) differs from the default.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="weld_stack_participant" is_default_profile="true">
    <rtps>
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
