<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of the gpi_ros node processes when discovery is not loopback-only
  (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET or SYSTEM_DEFAULT, ROS_STATIC_PEERS: several hosts).
  gpi_ros/process.py points FASTDDS_DEFAULT_PROFILES_FILE here unless it is already set;
  docs/deployment.md explains every setting and gives the figures.

  * Transports: UDPv4 only (useBuiltinTransports false), on every interface. No shared memory:
    a process SIGKILLed while holding the mutex of its shared-memory port blocks every writer
    pushing to it for Fast DDS's compiled-in 1 s (docs/reliability.md; the loopback profile's
    answer, UDP on 127.0.0.1, cannot reach other hosts). Without shared memory, processes in
    network namespaces of one machine also cannot bypass the emulated network (gpi_ros.netns).
  * Reliable writers announce a heartbeat every 10 ms (Fast DDS default 3 s) and answer a
    negative acknowledgement at once: a lost state or command packet is repaired within about
    a heartbeat, instead of holding the in-order delivery of every later sample for up to 3 s
    (reliable readers deliver in order). Readers answer heartbeats at once.
  Participant discovery and lease (20 s) are Fast DDS's defaults: a partition shorter than the
  lease keeps the match, and the reliable history (qos.depth, 10 s at 1 kHz) is delivered
  when the link returns.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>gpi_ros_udpv4</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="gpi_ros_network_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>gpi_ros_udpv4</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <data_writer profile_name="gpi_ros_network_writer" is_default_profile="true">
      <times>
        <heartbeat_period>
          <sec>0</sec>
          <nanosec>10000000</nanosec>
        </heartbeat_period>
        <nack_response_delay>
          <sec>0</sec>
          <nanosec>0</nanosec>
        </nack_response_delay>
      </times>
    </data_writer>
    <data_reader profile_name="gpi_ros_network_reader" is_default_profile="true">
      <times>
        <heartbeat_response_delay>
          <sec>0</sec>
          <nanosec>0</nanosec>
        </heartbeat_response_delay>
      </times>
    </data_reader>
  </profiles>
</dds>
