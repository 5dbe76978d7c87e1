"""The README's "With a full ROS 2 install" section, run exactly as printed with the real tools.

The commands are read from the README's ``console`` blocks of that section (``$ `` lines; a
trailing ``&`` runs the command in the background like a terminal of its own; the lines after a
command are what it must print, ``...`` standing for anything), so the README cannot drift.
They run one after the other in one bash, in a copy of the repository: `colcon build` of both
packages, `source install/setup.bash`, and everything else from that install space (ros2 launch
in both clock modes, ros2 run of every node, ros2 service call of the three services with good
and bad requests, ros2 param get/set good and bad, ros2 topic echo/hz, gpi-ros from PATH and
through ros2 run). At the end of each block the background commands get SIGINT (a terminal's
Ctrl-C, to their process group) and must exit 0. Independent truth for the lockstep launch: the
offline runner (`gpi-ros sim`'s core) on the same scenario, J per phase within 1 %.

Needs ros2cli/launch in the venv (../shared/ros2-tools/install.sh) and colcon (on PATH or
``GPI_ROS_COLCON``); skipped with the reason otherwise. About 5 minutes.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from gpi_ros.core.metrics import summarize
from gpi_ros.core.runner import run_scenario
from gpi_ros.core.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SECTION = "## With a full ROS 2 install"
VENV = Path(sys.prefix)
COLCON = os.environ.get("GPI_ROS_COLCON") or shutil.which("colcon")
COPY_IGNORE = shutil.ignore_patterns(".git", ".venv*", ".colcon*", "build", "install", "log", "runs", "__pycache__",
                                     "*.egg-info", ".pytest_cache")
#: wall-clock limit per command (the launches run 60 s of simulation; lockstep ~90 s here)
TIMEOUTS = {"colcon": 600.0, "ros2 launch": 600.0}
DEFAULT_TIMEOUT = 180.0


@dataclass
class Command:
    """One ``$`` line of the README: the command, whether it runs in the background, what it prints."""

    text: str
    background: bool
    expected: list[str] = field(default_factory=list)

    def patterns(self) -> list[re.Pattern]:
        """The expected lines as regular expressions (``...`` = anything on that line)."""
        return [re.compile(re.escape(line).replace(re.escape("..."), ".*")) for line in self.expected]

    def missing(self, output: str) -> list[str]:
        """Expected lines that ``output`` does not contain."""
        return [line for line, pattern in zip(self.expected, self.patterns()) if not pattern.search(output)]


def readme_blocks(text: str) -> list[list[Command]]:
    """The ``console`` blocks of the section, each a list of commands."""
    start = text.index(SECTION)
    end = text.find("\n## ", start + len(SECTION))
    section = text[start:end if end > 0 else len(text)]
    blocks = []
    for body in re.findall(r"```console\n(.*?)```", section, flags=re.S):
        commands: list[Command] = []
        for line in body.splitlines():
            if line.startswith("$ "):
                command = line[2:].strip()
                background = command.endswith("&")
                commands.append(Command(command.rstrip("&").strip(), background))
            elif line.strip() and commands:
                commands[-1].expected.append(line.strip())
        blocks.append(commands)
    return blocks


def test_the_readme_section_has_what_the_issue_asks_for():
    commands = [c.text for block in readme_blocks((ROOT / "README.md").read_text()) for c in block]
    joined = "\n".join(commands)
    for needed in ("colcon build", "source install/setup.bash", "ros2 pkg prefix gpi_ros", "command -v gpi-ros", "clock_mode:=lockstep", "record:=true",
                   "ros2 run gpi_ros plant_sim", "ros2 run gpi_ros gpi_controller", "ros2 run gpi_ros lqr_controller",
                   "ros2 run gpi_ros recorder", "/gpi/inject_damage", "/gpi/select_controller", "/gpi/reset",
                   "ros2 param set", "ros2 topic echo", "ros2 topic hz", "gpi-ros analyze", "ros2 run gpi_ros gpi-ros"):
        assert needed in joined, needed
    assert any(c.startswith("ros2 launch gpi_ros paper.launch.py") and "lockstep" not in c for c in commands)
    # the README says what each command prints (only `source` prints nothing)
    silent = [c.text for block in readme_blocks((ROOT / "README.md").read_text()) for c in block
              if not c.expected and not c.text.startswith("source ")]
    assert not silent, silent


class Shell:
    """One bash fed command by command; every command's output goes to its own log file."""

    def __init__(self, workdir: Path, env: dict[str, str]) -> None:
        self.workdir = workdir
        self.status = workdir / ".readme_status"
        self.status.write_text("")
        self.proc = subprocess.Popen(["bash", "--noprofile", "--norc"], stdin=subprocess.PIPE, text=True, cwd=workdir,
                                     env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        self.send("set -m")  # job control: every background command in a process group of its own
        self.count = 0

    def send(self, line: str) -> None:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def log(self, index: int) -> Path:
        return self.workdir / f".readme_cmd{index}.log"

    def run(self, command: Command) -> int:
        """Run ``command``; returns its index (its log is :meth:`log`)."""
        self.count += 1
        i = self.count
        if command.text.startswith("source "):
            self.send(f"{command.text}; echo rc {i} $? >> {self.status}")
        elif command.background:
            self.send(f"{command.text} > {self.log(i)} 2>&1 &")
            self.send(f"echo pid {i} $! >> {self.status}")
        else:
            self.send(f"{command.text} > {self.log(i)} 2>&1; echo rc {i} $? >> {self.status}")
        return i

    def stop(self, index: int, pid: int) -> None:
        """SIGINT to the background command's process group (Ctrl-C in its terminal), then its exit code."""
        self.send(f"kill -INT -- -{pid}; wait {pid}; echo rc {index} $? >> {self.status}")

    def wait_for(self, kind: str, index: int, timeout: float) -> int:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in self.status.read_text().splitlines():
                word, i, value = line.split()
                if word == kind and int(i) == index:
                    return int(value)
            if self.proc.poll() is not None:
                raise AssertionError(f"the shell exited ({self.proc.returncode})")
            time.sleep(0.1)
        raise AssertionError(f"command {index} gave no '{kind}' within {timeout:g} s:\n{self.output(index)[-3000:]}")

    def output(self, index: int) -> str:
        path = self.log(index)
        return path.read_text(errors="replace") if path.exists() else ""

    def close(self) -> None:
        try:
            self.proc.stdin.close()
            self.proc.wait(timeout=30)
        except (subprocess.TimeoutExpired, BrokenPipeError):
            os.killpg(self.proc.pid, signal.SIGKILL)


@pytest.fixture(scope="module")
def readme_run(tmp_path_factory):
    if not (VENV / "bin" / "ros2").exists():
        pytest.skip(f"ros2 (ros2cli) not in {VENV}: install the tools with ../shared/ros2-tools/install.sh .venv")
    if not COLCON:
        pytest.skip("colcon not found (pip install colcon-common-extensions into a venv of its own; "
                    "put it on PATH or set GPI_ROS_COLCON)")
    work = tmp_path_factory.mktemp("readme") / "gpi_ros"
    shutil.copytree(ROOT, work, ignore=COPY_IGNORE)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("AMENT_", "COLCON_", "PYTHONPATH"))}
    env.update({"PATH": f"{VENV / 'bin'}:{Path(COLCON).parent}:{env.get('PATH', '')}", "VIRTUAL_ENV": str(VENV),
                "AMENT_PREFIX_PATH": str(VENV), "CMAKE_PREFIX_PATH": str(VENV),
                "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    shell = Shell(work, env)
    results = []  # (command, exit code, output)
    try:
        for block in readme_blocks((ROOT / "README.md").read_text()):
            background = []
            for command in block:
                i = shell.run(command)
                if command.background:
                    background.append((command, i, shell.wait_for("pid", i, 10.0)))
                    continue
                timeout = next((t for key, t in TIMEOUTS.items() if command.text.startswith(key)), DEFAULT_TIMEOUT)
                code = shell.wait_for("rc", i, timeout)
                results.append((command, code, shell.output(i)))
            for command, i, pid in background:  # up (its first line printed) before it is stopped
                first = command.patterns()[:1]
                deadline = time.monotonic() + 60.0
                while first and not first[0].search(shell.output(i)) and time.monotonic() < deadline:
                    time.sleep(0.2)
            for command, i, pid in reversed(background):
                shell.stop(i, pid)
                results.append((command, shell.wait_for("rc", i, 30.0), shell.output(i)))
    finally:
        shell.close()
        # the daemon the first `ros2 param` call spawned (one per domain) is ours to stop
        subprocess.run([str(VENV / "bin" / "ros2"), "daemon", "stop"], cwd=work, env=env, capture_output=True, timeout=60)
    return work, results


def test_every_command_runs_and_prints_what_the_readme_says(readme_run):
    _, results = readme_run
    failures = []
    for command, code, output in results:
        ok_codes = (0, 124) if command.text.startswith("timeout ") else (0,)
        missing = command.missing(output)
        if code not in ok_codes or missing:
            failures.append(f"$ {command.text}\nexit code {code}; missing lines: {missing}\n{output[-2500:]}")
    assert not failures, "\n\n".join(failures)


def test_commands_ran_from_the_colcon_install_space(readme_run):
    work, results = readme_run
    assert (work / "install" / "gpi_ros" / "lib" / "gpi_ros" / "plant_sim").exists()
    outputs = {c.text: out.strip() for c, _, out in results}
    # the overlay wins over the venv (which has gpi_ros too), and gpi-ros is on PATH from it
    assert outputs["ros2 pkg prefix gpi_ros"] == str(work / "install" / "gpi_ros")
    assert outputs["command -v gpi-ros"] == str(work / "install" / "gpi_ros" / "bin" / "gpi-ros")


def test_lockstep_launch_reproduces_the_offline_runner_with_a_complete_bag(readme_run):
    work, _ = readme_run
    summary = json.loads((work / "runs" / "launch" / "analysis" / "summary.json").read_text())
    scenario = load_scenario(ROOT / "config" / "paper.yaml")
    offline = summarize(scenario, run_scenario(scenario, ["gpi", "lqr"]))
    for name in ("gpi", "lqr"):
        ros = summary["controllers"][name]
        assert ros["missing_samples"] == 0 and ros["samples"] == scenario.steps, name
        for phase_ros, phase_sim in zip(ros["J_phases"], offline["controllers"][name]["J_phases"]):
            assert phase_ros["J"] == pytest.approx(phase_sim["J"], rel=0.01), (name, phase_ros, phase_sim)
