"""Several "hosts" on one machine: Linux network namespaces joined by a bridge, for DDS tests.

A :class:`Testbed` builds one network namespace per host role (``structure``: the plant's
real-time computer, ``workstation``: the learners, ``logger``: the recorder) and one more,
the *switch*, holding a Linux bridge; every host is joined to the switch by a veth pair and
gets a 10.x address on its ``eth0``. Nothing is connected to the machine's real interfaces:
the veth pairs are created directly inside the namespaces, no namespace has a default route,
and DDS discovery is confined to ``eth0`` by a multicast route (``ROS_AUTOMATIC_DISCOVERY_RANGE=
SUBNET``) or by unicast peers (``ROS_STATIC_PEERS``).

Faults of the network, per host, made by the switch (nftables, table ``bridge gpi_ros_faults``
in the switch namespace, so the hosts see silent loss and no send errors):

* :meth:`Testbed.partition` / :meth:`Testbed.heal`: every frame from and to the host's port is
  dropped (its link stays up: a failed switch, a cable broken further on);
* :meth:`Testbed.set_loss`: ``percent`` % of the frames from and to the host are dropped, each
  direction apart (``numgen random mod 100 < N drop``; netem is not needed);
* :meth:`Testbed.link_down` / :meth:`Testbed.link_up`: the switch port goes down, the host's
  ``eth0`` loses its carrier (the kernel then takes about 1 s to pass traffic after ``link_up``).

Teardown is unconditional: :meth:`Testbed.close` stops the processes it started (by PID,
bounded: SIGINT, SIGTERM, SIGKILL) and deletes every namespace (which removes the veth pairs
and the nftables tables with them). It runs from ``with``, from :mod:`atexit` and from a
SIGTERM handler; namespaces of an earlier run whose process is gone (killed with SIGKILL)
are removed when the next testbed starts. Names carry a prefix and the creating PID
(``gpins-<pid>-<role>``).

Needs root (``CAP_SYS_ADMIN`` and ``CAP_NET_ADMIN``), ``ip`` (iproute2) and, for packet loss,
``nft`` (nftables); :func:`unavailable_reason` says what is missing.
"""

from __future__ import annotations

import atexit
import ipaddress
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from gpi_ros.core.errors import GpiRosError
from gpi_ros.process import ManagedProcess, ProcessGroup, network_fastdds_profile, node_command

#: Prefix of every namespace a testbed creates (``<prefix>-<pid>-<role>``).
NAME_PREFIX = "gpins"
#: Host roles of the default testbed.
DEFAULT_ROLES = ("structure", "workstation", "logger")
#: Subnet of the emulated network (host i gets address i + 1).
DEFAULT_SUBNET = "10.41.0.0/24"
#: DDS discovery modes: multicast on the subnet, unicast to the other hosts' addresses, or a
#: Fast DDS discovery server on the last host (the logger).
DISCOVERY_MODES = ("subnet", "static_peers", "discovery_server")
#: UDP port of the testbed's discovery server (Fast DDS's default).
DISCOVERY_SERVER_PORT = 11811
_NFT_TABLE = "gpi_ros_faults"


class NetnsError(GpiRosError):
    """A namespace, link or packet filter could not be set up or changed (the command and its output)."""


def unavailable_reason(need_nft: bool = False) -> str | None:
    """Why a testbed cannot be built on this machine, or None when it can.

    Checks for root, ``ip``, ``nft`` (with ``need_nft``) and that a namespace can actually be
    created (containers may forbid it even to root).
    """
    if os.geteuid() != 0:
        return "network namespaces need root (ip netns add): run as root"
    if shutil.which("ip") is None:
        return "the ip command (iproute2) is not installed"
    if need_nft and shutil.which("nft") is None:
        return "the nft command is not installed (apt-get install nftables; `make nftables` does it)"
    probe = f"{NAME_PREFIX}-{os.getpid()}-probe"
    done = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if done.returncode != 0:
        return f"ip netns add is not allowed here: {done.stderr.strip()}"
    subprocess.run(["ip", "netns", "delete", probe], capture_output=True)
    return None


@dataclass(frozen=True)
class Host:
    """One emulated host: its role, namespace, address and the switch port it hangs on."""

    role: str
    namespace: str
    address: str
    switch_port: str


class Testbed:
    """Hosts in network namespaces on one bridge, DDS node processes on them, network faults.

    Parameters
    ----------
    roles
        Host roles (2 or more), e.g. ``("structure", "workstation", "logger")``.
    log_dir
        Where the node processes' logs go (``<log_dir>/<name>.log``).
    domain_id
        ``ROS_DOMAIN_ID`` of every process.
    discovery
        ``"subnet"``: ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` and a multicast route on
        ``eth0``; ``"static_peers"``: no multicast route (a network without multicast) and
        ``ROS_STATIC_PEERS`` = the other hosts' addresses (unicast discovery);
        ``"discovery_server"``: no multicast route, a Fast DDS discovery server on the last host
        (:func:`discovery_server_command`) and ``ROS_DISCOVERY_SERVER`` = its address on every host.
    subnet
        IPv4 subnet of the emulated network (private; it exists only inside the namespaces).
    profile
        Fast DDS profile of the processes (default: ``config/fastdds_network.xml``).
    """

    def __init__(self, roles: Sequence[str] = DEFAULT_ROLES, log_dir: str | Path | None = None,
                 domain_id: int = 41, discovery: str = "subnet", subnet: str = DEFAULT_SUBNET,
                 profile: str | Path | None = None) -> None:
        if len(roles) < 2 or len(set(roles)) != len(roles) or not all(re.fullmatch(r"[a-z][a-z0-9]{0,11}", r)
                                                                      for r in roles):
            raise ValueError(f"roles: expected 2 or more distinct lower-case names (<= 12 chars), got {list(roles)}")
        if discovery not in DISCOVERY_MODES:
            raise ValueError(f"discovery: expected one of {', '.join(DISCOVERY_MODES)}, got {discovery!r}")
        network = ipaddress.ip_network(subnet)
        if not network.is_private or network.num_addresses < len(roles) + 2:
            raise ValueError(f"subnet: expected a private IPv4 subnet with room for {len(roles)} hosts, got {subnet}")
        remove_stale_namespaces()
        self.domain_id = int(domain_id)
        self.discovery = discovery
        self.profile = Path(profile) if profile else network_fastdds_profile()
        self.prefix = f"{NAME_PREFIX}-{os.getpid()}"
        self.switch = f"{self.prefix}-sw"
        hosts = list(network.hosts())
        self.hosts = {role: Host(role, f"{self.prefix}-{role}", str(hosts[i]), f"p{i}")
                      for i, role in enumerate(roles)}
        self.prefixlen = network.prefixlen
        self.log_dir = Path(log_dir) if log_dir else None
        self.groups: dict[str, ProcessGroup] = {}
        self._created: list[str] = []
        self._closed = False
        self._loss: dict[str, int] = {}
        self._cut: set[str] = set()
        atexit.register(self.close)
        self._previous_sigterm = signal.getsignal(signal.SIGTERM)
        self._sigterm_installed = self._previous_sigterm in (signal.SIG_DFL, None) and \
            threading.current_thread() is threading.main_thread()
        if self._sigterm_installed:  # a bench stopped with SIGTERM still tears down
            signal.signal(signal.SIGTERM, self._on_sigterm)
        try:
            self._build()
            if discovery == "discovery_server":
                self._start_discovery_server()
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ building
    def _build(self) -> None:
        self._add_namespace(self.switch)
        sw = ["ip", "-n", self.switch]
        _run(sw + ["link", "add", "br0", "type", "bridge", "mcast_snooping", "0"])
        _run(sw + ["link", "set", "br0", "up"])
        _run(sw + ["link", "set", "lo", "up"])
        for host in self.hosts.values():
            self._add_namespace(host.namespace)
            # both ends created inside their namespaces: nothing ever appears in the root namespace
            _run(["ip", "link", "add", "eth0", "netns", host.namespace, "type", "veth",
                  "peer", "name", host.switch_port, "netns", self.switch])
            _run(sw + ["link", "set", host.switch_port, "master", "br0"])
            _run(sw + ["link", "set", host.switch_port, "up"])
            ns = ["ip", "-n", host.namespace]
            _run(ns + ["link", "set", "lo", "up"])
            _run(ns + ["addr", "add", f"{host.address}/{self.prefixlen}", "dev", "eth0"])
            _run(ns + ["link", "set", "eth0", "up"])
            if self.discovery == "subnet":  # SPDP multicast 239.255.0.1 leaves through eth0; no default route
                _run(ns + ["route", "add", "224.0.0.0/4", "dev", "eth0"])
            routes = _run(ns + ["route", "show", "default"])
            if routes.strip():
                raise NetnsError(f"{host.namespace} has a default route ({routes.strip()}): refusing to run")

    def _start_discovery_server(self, timeout: float = 20.0) -> None:
        """Run the discovery server on the last host; wait until it says it started."""
        host = self.discovery_server_host
        proc = self.start(host.role, "discovery_server", discovery_server_command(host.address, DISCOVERY_SERVER_PORT))
        if proc.log_path is None:  # no log to read: give it a second
            time.sleep(1.0)
            return
        deadline = time.monotonic() + timeout
        while "Server started" not in proc.log():
            if proc.popen.poll() is not None or time.monotonic() > deadline:
                raise NetnsError(f"the discovery server on {host.role} did not start:\n{proc.log()[-2000:]}")
            time.sleep(0.05)

    @property
    def discovery_server_host(self) -> Host:
        """The host that runs the discovery server (the last role)."""
        return list(self.hosts.values())[-1]

    def _add_namespace(self, name: str) -> None:
        _run(["ip", "netns", "add", name])
        self._created.append(name)

    # ----------------------------------------------------------------- processes
    def environment(self, role: str) -> dict[str, str]:
        """DDS environment of the processes on ``role``: the testbed's domain, discovery confined to
        the emulated network, and the project's network Fast DDS profile (UDPv4 only)."""
        host = self.hosts[role]
        env = {"ROS_DOMAIN_ID": str(self.domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
               "FASTDDS_DEFAULT_PROFILES_FILE": str(self.profile)}
        if self.discovery == "static_peers":
            env["ROS_STATIC_PEERS"] = ";".join(h.address for h in self.hosts.values() if h is not host)
        elif self.discovery == "discovery_server":
            env["ROS_DISCOVERY_SERVER"] = f"{self.discovery_server_host.address}:{DISCOVERY_SERVER_PORT}"
        return env

    def group(self, role: str) -> ProcessGroup:
        """The process group of ``role`` (its environment: :meth:`environment`)."""
        if role not in self.hosts:
            raise ValueError(f"unknown host {role!r}; hosts: {', '.join(self.hosts)}")
        if role not in self.groups:
            self.groups[role] = ProcessGroup(self.log_dir, extra_env=self.environment(role))
        return self.groups[role]

    def start(self, role: str, name: str, command: Sequence[str]) -> ManagedProcess:
        """Run ``command`` on host ``role`` (``ip netns exec``, which execs it: the PID is the command's)."""
        return self.group(role).start(name, ["ip", "netns", "exec", self.hosts[role].namespace, *command])

    def start_node(self, role: str, name: str, executable: str, ros_args: Sequence[str] = (),
                   args: Sequence[str] = ()) -> ManagedProcess:
        """Run one of the package's nodes (:data:`gpi_ros.process.NODE_MODULES`) on host ``role``."""
        return self.start(role, name, node_command(executable, ros_args, args))

    def processes(self) -> list[ManagedProcess]:
        """Every process started on any host."""
        return [p for g in self.groups.values() for p in g.processes]

    def stop_processes(self, grace: float = 2.0) -> dict[str, int]:
        """Stop every process (bounded, by PID); returns the exit codes by process name."""
        codes: dict[str, int] = {}
        for group in self.groups.values():
            codes.update(group.stop(grace))
        return codes

    def logs(self) -> str:
        """Every process's log."""
        return "\n".join(g.logs() for g in self.groups.values())

    # -------------------------------------------------------------------- faults
    def partition(self, role: str) -> float:
        """Cut ``role`` off: the switch drops every frame from and to its port (the host's link stays
        up, as behind a failed switch or a broken cable further on); returns the wall time."""
        self._check_role(role)
        self._cut.add(role)
        self._apply_filters()
        return time.time()

    def heal(self, role: str) -> float:
        """End :meth:`partition` of ``role``; returns the wall time."""
        self._check_role(role)
        self._cut.discard(role)
        self._apply_filters()
        return time.time()

    def link_down(self, role: str) -> float:
        """Take the switch port of ``role`` down: its ``eth0`` loses the carrier; returns the wall time.

        Note: after :meth:`link_up` the kernel takes about a second to pass traffic again (its
        link watch rate-limits carrier events), as a real NIC renegotiating its link does.
        """
        _run(["ip", "-n", self.switch, "link", "set", self.hosts[role].switch_port, "down"])
        return time.time()

    def link_up(self, role: str) -> float:
        """Bring the switch port of ``role`` up again; returns the wall time."""
        _run(["ip", "-n", self.switch, "link", "set", self.hosts[role].switch_port, "up"])
        return time.time()

    def set_loss(self, role: str, percent: float) -> None:
        """Drop ``percent`` % (integer 0-100) of the frames from and to ``role``, each direction apart.

        nftables in the switch namespace (table ``bridge gpi_ros_faults``, forward hook:
        ``numgen random mod 100 < N drop`` on the host's port), so the host sees silent loss
        (no send errors). Raises :class:`NetnsError` when ``nft`` is missing or refuses.
        """
        self._check_role(role)
        if not (0 <= percent <= 100) or int(percent) != percent:
            raise ValueError(f"percent: expected an integer 0..100, got {percent!r}")
        self._loss[role] = int(percent)
        self._apply_filters()

    def lossy(self) -> list[str]:
        """Hosts with packet-loss rules (:meth:`set_loss` with a percent above 0)."""
        return [role for role, percent in self._loss.items() if percent > 0]

    def loss_counters(self, role: str) -> dict[str, int]:
        """Frames dropped so far by the loss rules of ``role``: ``{"from_host": n, "to_host": n}``."""
        out = _run(["ip", "netns", "exec", self.switch, "nft", "list", "table", "bridge", _NFT_TABLE], check=False)
        port = self.hosts[role].switch_port
        counts = {}
        for direction, key in (("iifname", "from_host"), ("oifname", "to_host")):
            match = re.search(rf'{direction} "{port}" numgen random mod 100 < \d+ counter packets (\d+)', out)
            if match:
                counts[key] = int(match.group(1))
        return counts

    def _check_role(self, role: str) -> None:
        if role not in self.hosts:
            raise ValueError(f"unknown host {role!r}; hosts: {', '.join(self.hosts)}")

    def _apply_filters(self) -> None:
        """Replace the switch's filter table with the current loss and partition rules (one transaction)."""
        if shutil.which("nft") is None:
            raise NetnsError("nft is not installed (apt-get install nftables; `make nftables` does it)")
        rules = []
        for role, host in self.hosts.items():
            if role in self._cut:
                rules += [f'iifname "{host.switch_port}" counter drop', f'oifname "{host.switch_port}" counter drop']
            elif self._loss.get(role, 0) > 0:
                rules += [f'{d} "{host.switch_port}" numgen random mod 100 < {self._loss[role]} counter drop'
                          for d in ("iifname", "oifname")]
        body = "\n    ".join(rules)
        text = (f"table bridge {_NFT_TABLE}\ndelete table bridge {_NFT_TABLE}\n"
                f"table bridge {_NFT_TABLE} {{\n  chain forward {{ type filter hook forward priority 0; "
                f"policy accept;\n    {body}\n  }}\n}}\n")
        _run(["ip", "netns", "exec", self.switch, "nft", "-f", "-"], stdin=text)

    def interface_counters(self, role: str) -> dict[str, int]:
        """``eth0`` packet counters of ``role`` (rx/tx packets and drops, from ``ip -s``)."""
        out = _run(["ip", "-n", self.hosts[role].namespace, "-s", "-j", "link", "show", "eth0"])
        stats = json.loads(out)[0]["stats64"]
        return {"rx_packets": stats["rx"]["packets"], "tx_packets": stats["tx"]["packets"],
                "rx_dropped": stats["rx"]["dropped"], "tx_dropped": stats["tx"]["dropped"]}

    # ------------------------------------------------------------------ teardown
    def close(self) -> None:
        """Stop every process and delete every namespace (idempotent; never raises)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.stop_processes()
        except Exception as exc:  # teardown must go on: the namespaces are removed below anyway
            print(f"gpi_ros.netns: stopping processes failed: {exc}", file=sys.stderr)
        for name in reversed(self._created):
            done = subprocess.run(["ip", "netns", "delete", name], capture_output=True, text=True)
            if done.returncode != 0 and name in list_namespaces():
                print(f"gpi_ros.netns: could not delete namespace {name}: {done.stderr.strip()}", file=sys.stderr)
        self._created.clear()
        atexit.unregister(self.close)
        if self._sigterm_installed and signal.getsignal(signal.SIGTERM) == self._on_sigterm:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)

    def _on_sigterm(self, signum, frame) -> None:
        self.close()  # restores the default handler
        os.kill(os.getpid(), signal.SIGTERM)

    def __enter__(self) -> "Testbed":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def list_namespaces() -> list[str]:
    """Names of the machine's network namespaces (``ip netns list``)."""
    out = _run(["ip", "netns", "list"], check=False)
    return [line.split()[0] for line in out.splitlines() if line.strip()]


def remove_stale_namespaces() -> list[str]:
    """Delete the namespaces of testbeds whose creating process is gone; returns their names."""
    removed = []
    for name in list_namespaces():
        match = re.fullmatch(rf"{NAME_PREFIX}-(\d+)-[a-z0-9]+", name)
        if match and not _alive(int(match.group(1))):
            subprocess.run(["ip", "netns", "delete", name], capture_output=True)
            removed.append(name)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _run(command: Sequence[str], check: bool = True, stdin: str | None = None) -> str:
    """Run an ip/nft command (30 s deadline); its stdout, or NetnsError naming it and its stderr."""
    done = subprocess.run(list(command), capture_output=True, text=True, input=stdin, timeout=30)
    if check and done.returncode != 0:
        raise NetnsError(f"{' '.join(command)} failed ({done.returncode}): {(done.stderr or done.stdout).strip()}")
    return done.stdout


def discovery_server_command(address: str, port: int = DISCOVERY_SERVER_PORT) -> list[str]:
    """The command that runs Fast DDS's discovery server (server id 0) on ``address:port`` from
    this venv's wheels: their ``fastdds discovery`` tool with this interpreter (the wheels'
    ``fastdds`` script calls the system's ``python3``) and the wheels' libraries on
    ``LD_LIBRARY_PATH`` (their ``fast-discovery-server`` binary does not find them by itself)."""
    prefix = Path(sys.prefix)
    libs = [prefix / "lib", *sorted(prefix.glob("lib/python3*/site-packages/ros_fastdds.libs"))]
    tool = prefix / "tools" / "fastdds" / "fastdds.py"
    if not tool.exists():
        raise NetnsError(f"the Fast DDS discovery tool is not in this venv ({tool}): is ros-fastdds installed?")
    return ["env", f"LD_LIBRARY_PATH={':'.join(map(str, libs))}", f"PATH={prefix / 'bin'}:{os.environ.get('PATH', '')}",
            sys.executable, str(tool), "discovery", "-i", "0", "-l", address, "-p", str(int(port))]
