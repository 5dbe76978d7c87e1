<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of every gpi_ros node process (gpi_ros/process.py points
  FASTDDS_DEFAULT_PROFILES_FILE here unless it is already set; so does the Makefile).

  User data (topics, services) is received on UDP loopback instead of a shared-memory port.
  Why: a process SIGKILLed while holding the mutex of its own shared-memory port leaves it
  locked, and every writer pushing to that port (the plant's 1 kHz state publisher) blocks in
  SharedMemManager::Port::try_push for Fast DDS's compiled-in 1 s interprocess lock timeout,
  once more when it regenerates the port (about 1 crash in 30; docs/reliability.md). The SHM
  transport's healthy_check_timeout_ms does not shorten that wait, and with
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST rmw_fastrtps installs its own SHM + UDPv4 transports
  (FASTDDS_BUILTIN_TRANSPORTS and <userTransports> cannot remove SHM), so the readers announce a
  UDP loopback locator instead. Data stays on 127.0.0.1.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="gpi_ros_participant" is_default_profile="true">
      <rtps>
        <defaultUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </defaultUnicastLocatorList>
      </rtps>
    </participant>
  </profiles>
</dds>
