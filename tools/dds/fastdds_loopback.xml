<?xml version="1.0" encoding="UTF-8"?>
<!--
  Loopback-only Fast DDS profile for hybrid-em (mandatory on shared machines: no multicast, no
  traffic on any interface but lo). Point FASTRTPS_DEFAULT_PROFILES_FILE at this file (Fast DDS 2.14
  ignores FASTDDS_DEFAULT_PROFILES_FILE); tools/ros_env.sh and tests/conftest.py do so. It is the
  second guard next to ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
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
      <!-- Shared memory between processes on this machine. -->
      <transport_descriptor>
        <transport_id>hybrid_em_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="hybrid_em_loopback" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>hybrid_em_udp_loopback</transport_id>
          <transport_id>hybrid_em_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
