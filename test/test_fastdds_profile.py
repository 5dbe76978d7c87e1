"""The project's Fast DDS profile: chosen by default, overridable, and in effect in node processes.

Why it exists (docs/reliability.md): a subscriber killed while holding the mutex of its
shared-memory port blocks every writer pushing to that port for Fast DDS's 1 s lock timeout;
with the profile, readers receive user data on UDP loopback and own no such port.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from gpi_ros.process import (NO_PROFILE_MARKER, ProcessGroup, describe_dds, fastdds_profile, network_fastdds_profile,
                             ros_environment, use_fastdds_profile)

NS = {"dds": "http://www.eprosima.com"}


def test_profile_is_chosen_unless_the_user_set_one():
    loopback = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    env = dict(loopback)
    use_fastdds_profile(env)
    assert Path(env["FASTDDS_DEFAULT_PROFILES_FILE"]) == fastdds_profile()
    mine = {**loopback, "FASTDDS_DEFAULT_PROFILES_FILE": "/etc/my_profile.xml"}
    use_fastdds_profile(mine)
    assert mine["FASTDDS_DEFAULT_PROFILES_FILE"] == "/etc/my_profile.xml"
    subnet = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}  # data on 127.0.0.1 would not reach other hosts:
    use_fastdds_profile(subnet)                            # the network profile instead
    assert Path(subnet["FASTDDS_DEFAULT_PROFILES_FILE"]) == network_fastdds_profile()


def test_launcher_environment_respects_the_users_discovery_range(monkeypatch):
    # issue 14: ros_environment forced LOCALHOST over the user's SUBNET, so hosts never connected
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    monkeypatch.delenv("FASTDDS_DEFAULT_PROFILES_FILE", raising=False)
    env = ros_environment(41)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert Path(env["FASTDDS_DEFAULT_PROFILES_FILE"]) == network_fastdds_profile()
    assert "ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET" in describe_dds(env) and "fastdds_network.xml" in describe_dds(env)
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE")
    assert ros_environment(41)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"  # the default stays loopback


def test_network_profile_uses_udpv4_only_and_short_heartbeats():
    root = ET.parse(network_fastdds_profile()).getroot()
    participant = root.find("dds:profiles/dds:participant", NS)
    assert participant.get("is_default_profile") == "true"
    assert participant.find("dds:rtps/dds:useBuiltinTransports", NS).text == "false"  # no shared memory
    ids = [t.text for t in participant.findall("dds:rtps/dds:userTransports/dds:transport_id", NS)]
    kinds = {d.find("dds:transport_id", NS).text: d.find("dds:type", NS).text
             for d in root.findall("dds:profiles/dds:transport_descriptors/dds:transport_descriptor", NS)}
    assert [kinds[i] for i in ids] == ["UDPv4"]
    period = root.find("dds:profiles/dds:data_writer/dds:times/dds:heartbeat_period", NS)
    assert int(period.find("dds:sec", NS).text) == 0 and int(period.find("dds:nanosec", NS).text) <= 20_000_000


def test_empty_value_means_no_profile_here_and_in_child_processes():
    none = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "FASTDDS_DEFAULT_PROFILES_FILE": ""}
    use_fastdds_profile(none)                      # passed on to child processes as it is
    assert none["FASTDDS_DEFAULT_PROFILES_FILE"] == ""
    use_fastdds_profile(none, drop_empty=True)     # not given to Fast DDS as an empty path...
    assert "FASTDDS_DEFAULT_PROFILES_FILE" not in none and none[NO_PROFILE_MARKER] == "1"
    child = dict(none)
    use_fastdds_profile(child)                     # ...and a child of that process keeps the choice
    assert "FASTDDS_DEFAULT_PROFILES_FILE" not in child


def test_profile_makes_the_default_participant_receive_on_udp_loopback():
    root = ET.parse(fastdds_profile()).getroot()
    participant = root.find("dds:profiles/dds:participant", NS)
    assert participant.get("is_default_profile") == "true"
    locators = participant.findall("dds:rtps/dds:defaultUnicastLocatorList/dds:locator/dds:udpv4/dds:address", NS)
    assert [a.text for a in locators] == ["127.0.0.1"]


def own_shm_ports(pid: int) -> set[str]:
    """``/dev/shm/fastdds_port*`` segments the process maps (its readers' ports; alone on its
    domain it maps no other participant's)."""
    text = Path(f"/proc/{pid}/maps").read_text()
    return {line.rsplit("/", 1)[-1] for line in text.splitlines() if "/dev/shm/fastdds_port" in line}


@pytest.mark.parametrize("profile", ["project", "none"])
def test_node_process_owns_no_shared_memory_port_with_the_profile(tmp_path, profile):
    extra = {} if profile == "project" else {"FASTDDS_DEFAULT_PROFILES_FILE": ""}
    with ProcessGroup(tmp_path / "logs", extra_env=extra) as group:  # alone on its own domain
        plant = group.start_node("plant", "plant_sim", ["-r", "__ns:=/profile_test"])
        group.wait(lambda: "plant_sim: " in plant.log_path.read_text() or not plant.running(), 60.0)
        assert plant.running(), plant.log_path.read_text()[-2000:]
        time.sleep(0.5)  # its readers exist once the node is built; give Fast DDS a moment anyway
        ports = own_shm_ports(plant.pid)
    if profile == "project":
        assert not ports, f"shared-memory ports mapped despite the profile: {sorted(ports)}"
    else:  # the control: without the profile Fast DDS gives the node's readers a shared-memory port
        assert ports


def test_profile_sets_large_socket_buffers_and_fast_heartbeats():
    # the "domain 77 freeze": a recorder's 208 KiB receive buffer overflowed, and the repairs of
    # the dropped reliable samples stalled the writers for 8-26 s (docs/benchmarks.md)
    root = ET.parse(fastdds_profile()).getroot()
    udp = root.find("dds:profiles/dds:transport_descriptors/dds:transport_descriptor", NS)
    assert udp.find("dds:type", NS).text == "UDPv4"
    assert int(udp.find("dds:receiveBufferSize", NS).text) >= 4 << 20
    assert int(udp.find("dds:sendBufferSize", NS).text) >= 4 << 20
    rtps = root.find("dds:profiles/dds:participant/dds:rtps", NS)
    assert rtps.find("dds:userTransports/dds:transport_id", NS).text == udp.find("dds:transport_id", NS).text
    assert rtps.find("dds:useBuiltinTransports", NS).text == "false"
    period = root.find("dds:profiles/dds:data_writer/dds:times/dds:heartbeat_period", NS)
    assert int(period.find("dds:sec", NS).text) == 0 and int(period.find("dds:nanosec", NS).text) <= 100_000_000


@pytest.mark.skipif(shutil.which("ss") is None, reason="needs ss (iproute2) to read socket buffer sizes")
def test_node_process_receives_on_sockets_with_the_profiles_buffer_size(tmp_path):
    with ProcessGroup(tmp_path / "logs") as group:
        plant = group.start_node("plant", "plant_sim", ["-r", "__ns:=/buffer_test"])
        group.wait(lambda: "plant_sim: " in plant.log_path.read_text() or not plant.running(), 60.0)
        assert plant.running(), plant.log_path.read_text()[-2000:]
        lines = subprocess.run(["ss", "-uampn"], capture_output=True, text=True, timeout=10).stdout.splitlines()
    base = 7400 + 250 * int(os.environ.get("ROS_DOMAIN_ID", "0"))  # RTPS well-known ports of the domain
    # the receiving (listen) sockets: discovery/user multicast (+0, +1) and unicast (+10/+11 + 2 x participant
    # id, a few participants here); not the ephemeral send sockets, which may land anywhere in the domain's
    # range above 32768 (a CI run at domain 193 had one at base + 243, with the kernel's default buffer)
    listening = {base, base + 1} | {base + offset + 2 * p for offset in (10, 11) for p in range(8)}
    sizes = {}
    for i, line in enumerate(lines[:-1]):
        if f"pid={plant.pid}," in line:
            port = int(line.split()[3].rsplit(":", 1)[1])
            if port in listening:
                sizes[port] = int(re.search(r"rb(\d+)", lines[i + 1]).group(1))
    assert sizes and min(sizes.values()) >= 4 << 20, sizes  # the kernel reports twice the 4 MiB asked for
