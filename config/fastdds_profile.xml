<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of every gpi_ros node process (gpi_ros/process.py points
  FASTDDS_DEFAULT_PROFILES_FILE here unless it is already set; so does the Makefile).

  User data (topics, services) is received on UDP loopback instead of a shared-memory port.
  Why: a process SIGKILLed while holding the mutex of its own shared-memory port leaves it
  locked, and every writer pushing to that port (the plant's 1 kHz state publisher) blocks in
  SharedMemManager::Port::try_push for Fast DDS's compiled-in 1 s interprocess lock timeout,
  once more when it regenerates the port (about 1 crash in 30; docs/reliability.md). The SHM
  transport's healthy_check_timeout_ms does not shorten that wait. The readers announce a UDP
  loopback locator, and the participant's only transport is the UDPv4 one below (userTransports,
  useBuiltinTransports false): a node process maps no shared-memory port at all
  (test/test_fastdds_profile.py). Data stays on 127.0.0.1.

  The UDP transport is the profile's own (userTransports, useBuiltinTransports false) so that
  its socket buffers can be set: 4 MiB each (the kernel's rmem_max here; it reports 8 MiB).
  With the default 208 KiB a receiving socket holds ~160 datagrams, 40 ms of the recorder's
  four 1 kHz streams; a recorder descheduled that long dropped datagrams (/proc/net/udp
  "drops" on its port went 0 -> 14 359 in 40 s), every dropped reliable sample was repaired
  from the writer's 10 000-deep history, the repairs overflowed the socket again, and the
  writers of the composed process stalled for 8-26 s: the "domain 77 freeze"
  (docs/benchmarks.md). Heartbeats every 50 ms (Fast DDS's default: 3 s) let a reader report
  a loss while the gap is a few samples long.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>gpi_ros_udp</transport_id>
        <type>UDPv4</type>
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="gpi_ros_participant" is_default_profile="true">
      <rtps>
        <defaultUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </defaultUnicastLocatorList>
        <userTransports>
          <transport_id>gpi_ros_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <data_writer profile_name="gpi_ros_writer" is_default_profile="true">
      <times>
        <heartbeat_period>
          <sec>0</sec>
          <nanosec>50000000</nanosec>
        </heartbeat_period>
      </times>
    </data_writer>
  </profiles>
</dds>
