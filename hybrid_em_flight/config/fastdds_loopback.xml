<?xml version="1.0" encoding="UTF-8"?>
<!--
  Loopback-only Fast DDS profile for hybrid-em (mandatory on shared machines: no multicast, no
  traffic on any interface but lo). Point FASTRTPS_DEFAULT_PROFILES_FILE at this file (Fast DDS 2.14
  ignores FASTDDS_DEFAULT_PROFILES_FILE); tools/ros_env.sh and tests/conftest.py do so. It is the
  second guard next to ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, under which rmw_fastrtps adds
  transports of its own beside this one: shared memory, and UDPv4 towards the initial peers on
  127.0.0.1 (its participants' range, 32 per host and domain). This profile adds no shared-memory
  transport itself; rmw's cannot be removed here, so a SIGKILLed process (the fault flights kill
  nodes) still leaves its port segments in /dev/shm.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <!-- UDPv4 on the loopback interface only. -->
      <transport_descriptor>
        <transport_id>hybrid_em_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="hybrid_em_loopback" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>hybrid_em_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <!-- Participant announcements every 0.1 s instead of 3 s. A participant started
                 after another is found only when the earlier one next announces itself (the
                 late joiner's own initial announcements were measured not to make the match:
                 1.6-2.1 s with 3 s, 0.04-0.13 s with 0.2 s), so this period bounds the
                 discovery of every node started late, such as the plant of `make flight`.
                 Cost: about 0.7 % of a core per idle participant (0.15 % with 3 s). -->
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>100000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>

    <!-- Reliable writers' periodic heartbeat every 0.1 s instead of 3 s. A writer that matches
         a reader before the reader has matched it sends its history (transient-local) to a
         reader that drops it, and resends what the reader then asks for at its next heartbeat:
         the recorder of a busy fleet test, matched to the energy manager at the flight's end,
         got 2 of its 12 setpoints before stopping. A writer heartbeats only while a reader has
         not acknowledged its samples. -->
    <data_writer profile_name="hybrid_em_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
