"""ROS 2 command-line arguments and which parameter-file sections apply to a node (no rclpy).

rcl applies a ``--params-file`` section to a node when the section's key matches the node's
fully qualified name: ``/ns/name`` exactly, or a pattern where ``*`` stands for one name token
and ``/**`` for any number of namespace tokens (``/**:`` is every node, ``/**/plant_sim:``
every ``plant_sim``). A key may also be nested (``gpi: {gpi_controller: {ros__parameters:
...}}`` is ``/gpi/gpi_controller``). A file whose sections all name other nodes is accepted
silently by rcl; :func:`unused_file_warnings` says so, so that a node never starts with its
defaults unnoticed.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Iterable, Sequence

import yaml

PARAMS_KEY = "ros__parameters"


def without_ros_args(args: Sequence[str]) -> list[str]:
    """``args`` without the ``--ros-args ... [--]`` parts (``ros2 launch`` appends ``--ros-args``
    to every executable it starts, also to plain command-line tools)."""
    kept, in_ros = [], False
    for token in args:
        if token == "--ros-args":
            in_ros = True
        elif in_ros and token == "--":
            in_ros = False
        elif not in_ros:
            kept.append(token)
    return kept


def _flag_values(args: Sequence[str], flags: tuple[str, ...]) -> list[str]:
    """The values following any of ``flags`` inside the ``--ros-args ... [--]`` parts of ``args``, in order."""
    values, in_ros = [], False
    tokens = list(args)
    for i, token in enumerate(tokens):
        if token == "--ros-args":
            in_ros = True
        elif token == "--":
            in_ros = False
        elif in_ros and token in flags and i + 1 < len(tokens):
            values.append(tokens[i + 1])
    return values


def params_file_arguments(args: Sequence[str]) -> list[str]:
    """The ``--params-file FILE`` values of the ``--ros-args`` parts of a command line, in order."""
    return _flag_values(args, ("--params-file",))


def parameter_arguments(args: Sequence[str], fqn: str) -> list[str]:
    """The parameter names the ``-p``/``--param NAME:=VALUE`` values of the ``--ros-args`` parts of a
    command line set for the node ``fqn`` (``-p NODE:NAME:=VALUE`` only when NODE names it, as a
    parameter-file section key would: :func:`key_matches`)."""
    names = []
    for rule in _flag_values(args, ("-p", "--param")):
        target, _, name = rule.split(":=", 1)[0].rpartition(":")
        if ":=" in rule and (not target or key_matches(target, fqn)):
            names.append(name)
    return names


def sections(document: object) -> dict[str, dict]:
    """``{node key: parameters}`` of a parameter file's YAML document (nested keys joined with ``/``)."""
    found: dict[str, dict] = {}

    def walk(prefix: str, value: object) -> None:
        if not isinstance(value, dict):
            return
        for key, sub in value.items():
            if key == PARAMS_KEY:
                found[prefix or "/"] = _flat(sub)
            else:
                walk(f"{prefix.rstrip('/')}/{str(key).strip('/')}", sub)

    walk("", document)
    return found


def key_matches(key: str, fqn: str) -> bool:
    """True when section ``key`` (a node name, possibly with ``*`` and ``/**``) names node ``fqn``."""
    key = key if key.startswith("/") else "/" + key
    pattern = "".join("(/[^/]+)*" if part == "/**" else re.escape(part).replace(r"\*", "[^/]*")
                      for part in re.split(r"(/\*\*)", key) if part)
    return re.fullmatch(pattern, fqn) is not None


def unused_file_warnings(files: Iterable[str | Path], fqn: str, declared: Iterable[str]) -> list[str]:
    """What a node called ``fqn`` that declares ``declared`` should say about its parameter files.

    One warning per file that has no section for this node (the node then runs with its
    defaults: the classic misnamed-section mistake), and one per file whose matching sections
    set parameters the node does not declare (misspelt names, ignored by rcl).
    """
    declared = set(declared)
    warnings = []
    for path in files:
        try:
            document = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as exc:  # rcl already refused an unreadable file
            warnings.append(f"--params-file {path}: cannot read it ({exc})")
            continue
        every = sections(document)
        mine = {key: values for key, values in every.items() if key_matches(key, fqn)}
        if not mine:
            warnings.append(f"--params-file {path} sets NOTHING for node {fqn}: none of its sections "
                            f"({', '.join(every) or 'none'}) matches this node's name, so the node runs with its "
                            f"DEFAULT parameters. Name a section '{fqn}:' or '/**/{fqn.rsplit('/', 1)[-1]}:', or "
                            f"give the node the name the file uses (-r __node:=NAME, -r __ns:=/NS)")
            continue
        unknown = sorted({name for values in mine.values() for name in values} - declared)
        if unknown:
            warnings.append(f"--params-file {path}: {', '.join(unknown)} (section {', '.join(mine)}) "
                            f"not declared by {fqn}: ignored")
    return warnings


def _flat(values: object, prefix: str = "") -> dict:
    """Nested parameter maps as dotted names (``{'a': {'b': 1}}`` -> ``{'a.b': 1}``)."""
    if not isinstance(values, dict):
        return {}
    flat = {}
    for key, value in values.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flat(value, name + "."))
        else:
            flat[name] = value
    return flat
