"""The stack across emulated hosts (issue 14): a partition of the workstation, packet loss on its
link, and the testbed's teardown. Network namespaces need root and nft (nftables, `make nftables`);
elsewhere these tests are skipped with the reason.

Short runs at 200 Hz (about 1 min in all); bench/hosts.py measures the full set (docs/deployment.md).
"""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

from gpi_ros import netfaults
from gpi_ros.analysis import analyze
from gpi_ros.netns import Testbed as Hosts
from gpi_ros.netns import list_namespaces, remove_stale_namespaces, unavailable_reason

REASON = unavailable_reason(need_nft=True)
pytestmark = pytest.mark.skipif(REASON is not None, reason=f"no emulated hosts on this machine: {REASON}")
DOMAIN = 41


def test_testbed_has_no_route_out_and_leaves_nothing_behind(tmp_path):
    with Hosts(("structure", "workstation"), tmp_path, domain_id=DOMAIN) as bed:
        names = [bed.switch] + [h.namespace for h in bed.hosts.values()]
        assert set(names) <= set(list_namespaces())
        for host in bed.hosts.values():
            routes = subprocess.run(["ip", "-n", host.namespace, "route", "show"], capture_output=True,
                                    text=True, check=True).stdout
            assert "default" not in routes and "224.0.0.0/4 dev eth0" in routes
            links = subprocess.run(["ip", "-n", host.namespace, "-o", "link", "show"], capture_output=True,
                                   text=True, check=True).stdout
            assert sorted(line.split(":")[1].strip().split("@")[0] for line in links.splitlines()) == ["eth0", "lo"]
        env = bed.environment("workstation")
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET" and env["ROS_DOMAIN_ID"] == str(DOMAIN)
        assert env["FASTDDS_DEFAULT_PROFILES_FILE"].endswith("fastdds_network.xml")
    assert not set(names) & set(list_namespaces())


def test_namespaces_of_a_killed_run_are_removed_by_the_next(tmp_path):
    child = subprocess.run([sys.executable, "-c", (
        "import os, signal; from gpi_ros.netns import Testbed; bed = Testbed(('a1', 'b1')); "
        "print(bed.prefix, flush=True); os.kill(os.getpid(), signal.SIGKILL)")],
        capture_output=True, text=True, timeout=60)
    assert child.returncode == -signal.SIGKILL
    prefix = child.stdout.strip()
    left = [n for n in list_namespaces() if n.startswith(prefix + "-")]
    assert len(left) == 3  # a SIGKILL runs no teardown: switch, a1, b1 are still there...
    removed = remove_stale_namespaces()  # ...until the next testbed starts (it calls this)
    assert set(left) <= set(removed)
    assert not [n for n in list_namespaces() if n.startswith(prefix + "-")]


def test_partition_of_the_workstation_hands_over_to_the_failsafe_and_back(tmp_path):
    # the workstation is cut off for 1 s at t = 5 s (200 Hz, failsafe.timeout 0.1 s: the machine, shared
    # with other runs, stalls the processes for tens of ms). The nodes use UDPv4 only (the network
    # profile): with shared memory the cut would not stop the data at all
    timeout = 0.1
    result = netfaults.measure_partitions(tmp_path, gaps=(1.0,), rate_hz=200.0, failsafe_timeout=timeout,
                                          first_at=5.0, settle=4.0, domain_id=DOMAIN)
    gap = result.gaps[0]
    print(gap, result.not_received, result.restarts, result.spurious_failsafe)
    assert gap.failsafe_after_s is not None and gap.failsafe_after_s <= timeout + 0.05   # the bound
    assert gap.drives_again_after_s is not None and gap.drives_again_after_s <= 1.0
    assert result.restarts == []            # a cut is not a damage: no change detection, no restart from W0
    assert result.missing_states == 0       # the recorder on the logger lost nothing
    # the reliable history reached the learner after the cut (its own count: it answers only the newest of a backlog)
    assert result.not_received.gaps == 0 and result.not_received.received > 0
    # `gpi-ros analyze` shows the fail-safe interval and the controller's silence around the cut
    summary = analyze([result.bag], tmp_path / "analysis")
    block = summary["controllers"]["gpi"]
    cut = next(i for i in block["failsafe"]["intervals"] if i["samples"] >= 0.5 * 200)  # >= 0.5 s of fail-safe
    # from the last on-time command (an upper bound of the silence: late commands also reset the timeout)
    assert cut["silent_before_s"] >= timeout - 0.5 / 200  # stamps of two processes, half a period
    # the recorder's reception times show the controller silent for the cut, overlapping that interval
    assert any(s["source"] == "gpi" and s["duration_s"] >= 0.9 and s["sim_from"] <= cut["end"]
               and s["sim_to"] >= cut["start"] for s in block["silences"]), block["silences"]


def test_ten_percent_loss_keeps_the_learner_exact(tmp_path):
    # 10 % of the workstation's frames dropped in each direction from the start (200 Hz, 10 s)
    result = netfaults.measure_loss(tmp_path, 10, "gpi", rate_hz=200.0, duration=10.0, domain_id=DOMAIN)
    print(result)
    assert result.dropped_packets.get("from_host", 0) > 0 and result.dropped_packets.get("to_host", 0) > 0
    assert result.not_received.gaps == 0 and result.missing_states == 0  # reliable repair: every sample arrived
    assert result.stable and result.restarts == 0
    assert result.gain_error is not None and result.gain_error <= 0.01  # K* within 1 %
    assert result.failsafe_share <= 0.1


def test_node_on_an_emulated_host_uses_no_shared_memory(tmp_path):
    # the network profile: UDPv4 only, so no reader owns a shared-memory port (no crashed-reader stall,
    # docs/reliability.md) and nothing passes a cut link through /dev/shm, which the namespaces share
    from test_fastdds_profile import own_shm_ports

    with Hosts(("structure", "workstation"), tmp_path, domain_id=DOMAIN) as bed:
        plant = bed.start_node("structure", "plant", "plant_sim", ["-r", "__ns:=/shm_probe"])
        bed.group("structure").wait(lambda: "plant_sim: " in plant.log() or not plant.running(), 60.0,
                                    what="the plant node built")
        assert plant.running(), plant.log()[-2000:]
        assert "fastdds_network.xml" in plant.log()  # it says which profile it uses
        assert not own_shm_ports(plant.pid)


def test_pair_across_hosts_through_a_discovery_server(tmp_path):
    # no multicast route on any host: the plant and the controller find each other only through
    # the Fast DDS discovery server the testbed runs on its last host (docs/deployment.md)
    figures = netfaults.measure_loop(tmp_path, "hosts", rate_hz=200.0, duration=3.0, domain_id=DOMAIN,
                                     discovery="discovery_server")
    print(figures)
    assert figures.samples >= 0.8 * 3.0 * 200.0
    assert figures.missed_share < 0.5  # the closed loop ran (a loaded machine misses some periods)
    logs = [p for p in tmp_path.rglob("discovery_server.log")]
    assert logs and "Server started" in logs[0].read_text(), list(tmp_path.rglob("*.log"))
