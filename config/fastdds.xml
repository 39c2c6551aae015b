<?xml version="1.0" encoding="UTF-8" ?>
<!-- The Fast DDS profile every process of the worm loads (worm_ros.runtime.use_dds_profile),
     unless FASTRTPS_DEFAULT_PROFILES_FILE or FASTDDS_DEFAULT_PROFILES_FILE names another.

     Reliable writers announce what they sent with a heartbeat every 50 ms instead of Fast
     DDS's default 3 s. A reader acknowledges on a heartbeat, and asks then for what it missed,
     so: a sample lost on its first send (a reader's shared-memory queue full on a busy
     machine) comes again within ~50 ms instead of ~3 s, and a publisher that waits for its
     readers' acknowledgment (the valve controller's last vent, before its process ends)
     gets it within ~50 ms (bench/dds_ack.py times it with this profile and without). Heartbeats
     go out only while a sample is unacknowledged.

     Every participant sends its data over UDP, never through shared memory: its data locators
     are UDPv4 only, so no peer pushes into a shared-memory port of it. A port's lock lives in
     /dev/shm, and a process that dies with a thread inside it (SIGKILL, a teardown cut short)
     leaves it held: Fast DDS 2.14 then waits 1 s on every send to that port (its boost locks
     time out after 1 s and it tries again), which stalled a node's stop past its grace.
     rmw_fastrtps adds a shared-memory transport of its own on the LOCALHOST discovery range;
     with no shared-memory locator announced it carries nothing. Discovery keeps rmw's
     locators (LOCALHOST: unicast on this host; SUBNET: multicast). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="worm_participant" is_default_profile="true">
    <rtps>
      <defaultUnicastLocatorList>
        <locator><udpv4/></locator>
      </defaultUnicastLocatorList>
    </rtps>
  </participant>
  <data_writer profile_name="worm_reliable_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
