<?xml version="1.0" encoding="UTF-8" ?>
<!-- The Fast DDS profile every process of the worm loads (worm_ros.runtime.use_dds_profile),
     unless FASTRTPS_DEFAULT_PROFILES_FILE or FASTDDS_DEFAULT_PROFILES_FILE names another.

     Reliable writers announce what they sent with a heartbeat every 50 ms instead of Fast
     DDS's default 3 s. A reader acknowledges on a heartbeat, and asks then for what it missed,
     so: a sample lost on its first send (a reader's shared-memory queue full on a busy
     machine) comes again within ~50 ms instead of ~3 s, and a publisher that waits for its
     readers' acknowledgment (the valve controller's last vent, before its process ends)
     gets it within ~50 ms (bench/dds_ack.py times it with this profile and without). Heartbeats
     go out only while a sample is unacknowledged. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="worm_reliable_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
