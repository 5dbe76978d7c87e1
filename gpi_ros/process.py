"""Starting and stopping ROS 2 node processes (the pip-only stand-in for ``ros2 launch``).

Every process gets the user's ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (``LOCALHOST``, loopback only,
when it is not set), the caller's ``ROS_DOMAIN_ID`` and a Fast DDS profile: with loopback
discovery ``config/fastdds_profile.xml``, with any other range (several hosts)
``config/fastdds_network.xml`` (unless ``FASTDDS_DEFAULT_PROFILES_FILE`` is set; an empty value
means none); :func:`describe_dds` says what a process uses;
stopping is always bounded: SIGINT, then SIGTERM, then SIGKILL, each with a deadline.
Only the processes this module started are signalled, by PID.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping, MutableMapping, Sequence

#: Executable name -> module whose ``main`` it runs (console_scripts of setup.py, gpi_ros.entry_points).
NODE_MODULES = {
    "plant_sim": "plant_sim.plant_node",
    "gpi_controller": "gpi_ros.nodes.gpi_controller",
    "lqr_controller": "gpi_ros.nodes.lqr_controller",
    "recorder": "gpi_ros.nodes.recorder",
    "composed": "gpi_ros.compose",
}


#: Fast DDS profile of the node processes: user data over UDP loopback, not shared memory, so a
#: crashed subscriber cannot block a publisher for a second (see the file and docs/reliability.md).
FASTDDS_PROFILE_NAME = "fastdds_profile.xml"
#: Fast DDS profile with any other discovery range (several hosts): UDPv4 only, no shared memory
#: (no crashed-reader stall, and namespaces of one machine cannot bypass their network), short
#: heartbeats so that a lost packet is repaired within milliseconds (docs/deployment.md).
FASTDDS_NETWORK_PROFILE_NAME = "fastdds_network.xml"


def fastdds_profile(name: str = FASTDDS_PROFILE_NAME) -> Path | None:
    """``config/<name>`` of the source tree, else of the installed package's share
    directory (the ament index of a colcon install, or this interpreter's prefix)."""
    candidates = [Path(__file__).resolve().parents[1] / "config" / name]
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            candidates.append(Path(get_package_share_directory("gpi_ros")) / "config" / name)
        except PackageNotFoundError:
            pass
    except ImportError:  # not a ROS environment
        pass
    candidates.append(Path(sys.prefix) / "share" / "gpi_ros" / "config" / name)
    return next((c for c in candidates if c.is_file()), None)


def network_fastdds_profile() -> Path:
    """``config/fastdds_network.xml`` (the multi-host profile); FileNotFoundError when it is missing."""
    profile = fastdds_profile(FASTDDS_NETWORK_PROFILE_NAME)
    if profile is None:
        raise FileNotFoundError(f"{FASTDDS_NETWORK_PROFILE_NAME} not found in the source tree or the package share")
    return profile


#: Set (to "1") when the user asked for no profile (an empty FASTDDS_DEFAULT_PROFILES_FILE) in a
#: process that then removed the empty value: its child processes keep that choice.
NO_PROFILE_MARKER = "GPI_ROS_NO_FASTDDS_PROFILE"


def use_fastdds_profile(env: MutableMapping[str, str], drop_empty: bool = False) -> None:
    """Point ``FASTDDS_DEFAULT_PROFILES_FILE`` at the project's profile unless it is set.

    With loopback discovery (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) the loopback profile
    (data on 127.0.0.1, which other hosts cannot reach); with any other range the network
    profile (UDPv4 on every interface, no shared memory). A value set but empty means
    no profile at all (Fast DDS's defaults); it is passed on to child processes as it is,
    and removed (``drop_empty``) in the process about to create its DDS participant, since
    Fast DDS would report an error parsing an empty path; :data:`NO_PROFILE_MARKER` then
    remembers the choice for that process's children.
    """
    value = env.get("FASTDDS_DEFAULT_PROFILES_FILE")
    if value is None:
        if env.get(NO_PROFILE_MARKER) == "1":
            return
        name = FASTDDS_PROFILE_NAME if env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST" \
            else FASTDDS_NETWORK_PROFILE_NAME
        profile = fastdds_profile(name)
        if profile is None:
            print(f"gpi_ros: warning: {name} not found; Fast DDS defaults "
                  "(shared memory) are used", file=sys.stderr)
            return
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(profile)
    elif not value and drop_empty:
        del env["FASTDDS_DEFAULT_PROFILES_FILE"]
        env[NO_PROFILE_MARKER] = "1"


def local_ros_defaults() -> None:
    """For a process about to call ``rclpy.init``: loopback discovery unless the user chose
    otherwise, and the project's Fast DDS profile (:func:`use_fastdds_profile`). A process that
    talks beyond loopback says so on stderr (:func:`describe_dds`)."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    use_fastdds_profile(os.environ, drop_empty=True)
    if os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] != "LOCALHOST" or os.environ.get("ROS_STATIC_PEERS"):
        print(f"gpi_ros: {describe_dds(os.environ)}", file=sys.stderr, flush=True)


def describe_dds(env: Mapping[str, str]) -> str:
    """One line saying which DDS settings ``env`` gives a node process (domain, discovery, profile)."""
    profile = env.get("FASTDDS_DEFAULT_PROFILES_FILE")
    if profile is None:
        profile = "none (Fast DDS defaults)" if env.get(NO_PROFILE_MARKER) == "1" else "none found"
    return (f"DDS: ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0 (unset)')}, "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'unset (SUBNET)')}, "
            f"ROS_STATIC_PEERS={env.get('ROS_STATIC_PEERS') or 'none'}, "
            f"FASTDDS_DEFAULT_PROFILES_FILE={profile or 'empty (Fast DDS defaults)'}")


def ros_environment(domain_id: int | None = None, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for a node process: the user's discovery range (``LOCALHOST`` when unset),
    the domain id, unbuffered output, ``extra`` (applied last), then the Fast DDS profile
    (:func:`use_fastdds_profile`)."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env.update(extra or {})
    use_fastdds_profile(env)
    return env


def node_command(executable: str, ros_args: Sequence[str] = (), args: Sequence[str] = ()) -> list[str]:
    """Command line running one of the package's nodes with this interpreter, as its console script
    does (:mod:`gpi_ros.entry_points`: the stop-signal handler first, ``os._exit`` at the end)."""
    if executable not in NODE_MODULES:
        raise ValueError(f"unknown node {executable!r}; known: {', '.join(NODE_MODULES)}")
    command = [sys.executable, "-m", "gpi_ros.entry_points", executable, *args]
    if ros_args:
        command += ["--ros-args", *ros_args]
    return command


@dataclass
class ManagedProcess:
    """A started process, its log file and how it was started."""

    name: str
    command: list[str]
    popen: subprocess.Popen
    log_path: Path | None
    started: float = field(default_factory=time.monotonic)

    @property
    def pid(self) -> int:
        """OS process id."""
        return self.popen.pid

    def running(self) -> bool:
        """True while the process has not exited."""
        return self.popen.poll() is None

    def log(self) -> str:
        """What the process wrote so far (stdout and stderr)."""
        return self.log_path.read_text(errors="replace") if self.log_path and self.log_path.exists() else ""


def clean_shared_memory(timeout: float = 20.0) -> str:
    """Remove Fast DDS shared-memory segments and ports no live process uses (``fastdds shm clean``).

    Processes killed with SIGKILL cannot unlink their segments in /dev/shm; segments still in use
    by running processes (other runs included) are left alone. Returns the tool's output
    ("" when the tool is not installed).
    """
    tool = Path(sys.prefix) / "tools" / "fastdds" / "fastdds.py"
    if not tool.exists():
        return ""
    try:
        done = subprocess.run([sys.executable, str(tool), "shm", "clean"], capture_output=True, text=True,
                              timeout=timeout, env=ros_environment())
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"fastdds shm clean failed: {exc}"
    return (done.stdout + done.stderr).strip()


class ProcessGroup:
    """A set of node processes started together and always stopped together.

    Use as a context manager; :meth:`stop` is bounded (``grace`` seconds per signal).
    """

    def __init__(self, log_dir: str | Path | None = None, domain_id: int | None = None,
                 extra_env: Mapping[str, str] | None = None) -> None:
        self.log_dir = Path(log_dir) if log_dir else None
        if self.log_dir:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = ros_environment(domain_id, extra_env)
        self.processes: list[ManagedProcess] = []

    def start(self, name: str, command: Sequence[str]) -> ManagedProcess:
        """Start ``command`` as process ``name`` (its output goes to ``<log_dir>/<name>.log``)."""
        log_path = self.log_dir / f"{name.strip('/').replace('/', '_')}.log" if self.log_dir else None
        out = open(log_path, "w") if log_path else subprocess.DEVNULL
        try:
            popen = subprocess.Popen(list(command), env=self.env, stdout=out, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        finally:
            if log_path:
                out.close()
        proc = ManagedProcess(name, list(command), popen, log_path)
        self.processes.append(proc)
        return proc

    def start_node(self, name: str, executable: str, ros_args: Sequence[str] = (),
                   args: Sequence[str] = ()) -> ManagedProcess:
        """Start one of the package's nodes (see :data:`NODE_MODULES`)."""
        return self.start(name, node_command(executable, ros_args, args))

    def wait(self, condition: Callable[[], bool], timeout: float, poll: float = 0.05,
             what: str = "condition") -> None:
        """Wait until ``condition()`` is true; raise TimeoutError (with the logs) after ``timeout`` s.

        Also fails early when a process of the group exited with an error.
        """
        deadline = time.monotonic() + timeout
        while not condition():
            for proc in self.processes:
                code = proc.popen.poll()
                if code not in (None, 0):
                    raise RuntimeError(f"{proc.name} exited with code {code} while waiting for {what}:\n{proc.log()}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout:g} s waiting for {what}\n{self.logs()}")
            time.sleep(poll)

    def stop(self, grace: float = 2.0) -> dict[str, int]:
        """Stop every process (SIGINT, then SIGTERM, then SIGKILL); returns the exit codes."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            alive = [p for p in self.processes if p.running()]
            if not alive:
                break
            for proc in alive:
                try:
                    os.kill(proc.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + grace
            while time.monotonic() < deadline and any(p.running() for p in alive):
                time.sleep(0.02)
        codes = {p.name: p.popen.wait() for p in self.processes}
        if any(code == -signal.SIGKILL for code in codes.values()):
            clean_shared_memory()  # a killed process leaves its Fast DDS segments behind
        return codes

    def logs(self) -> str:
        """Every process's log, headed by its name."""
        return "\n".join(f"--- {p.name} (pid {p.pid}) ---\n{p.log()}" for p in self.processes)

    def __enter__(self) -> "ProcessGroup":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
