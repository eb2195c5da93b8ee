"""The Zenoh key layout (docs/keys.md). One vehicle prefix, then a plane, then the name.

    fel/{machine}/sig/{name}         measurements and estimates      binary signal, drop
    fel/{machine}/cmd/{name}         actuator commands               binary signal, block, express, high prio
    fel/{machine}/sim/truth/{name}   simulator ground truth          binary signal, drop
    fel/{machine}/sim/tick           lockstep tick exchange          JSON
    fel/{machine}/fault/{plugin}     faults raised and cleared       JSON, block, express
    fel/{machine}/stat/{plugin}      execution-time statistics       JSON, drop
    fel/{machine}/stat/scheduler     tick lateness, overruns         JSON, drop
    fel/{machine}/param/{plugin}     queryable: get / set params     JSON
    fel/{machine}/meta               queryable: signal catalogue     JSON
    fel/{machine}/alive/{plugin}     liveliness token
"""

from __future__ import annotations

import re

PREFIX = "fel"
_CHUNK = re.compile(r"^[a-z0-9][a-z0-9_\-.]*$")

PLANE_KEYS = {"sig": "sig", "cmd": "cmd", "truth": "sim/truth"}


def chunk(value: str, what: str) -> str:
    """A key chunk: lowercase, never empty, no '/', '*', '$', '?', '#', '@'."""
    if not _CHUNK.match(value):
        raise ValueError(f"{what} {value!r} is not a valid key chunk (lowercase letters, digits, _ - .)")
    return value


def machine_prefix(machine: str) -> str:
    return f"{PREFIX}/{chunk(machine, 'machine name')}"


def signal_key(machine: str, plane: str, name: str) -> str:
    return f"{machine_prefix(machine)}/{PLANE_KEYS[plane]}/{chunk(name, 'signal name')}"


def fault_key(machine: str, plugin: str) -> str:
    return f"{machine_prefix(machine)}/fault/{chunk(plugin, 'plugin name')}"


def stat_key(machine: str, plugin: str) -> str:
    return f"{machine_prefix(machine)}/stat/{chunk(plugin, 'plugin name')}"


def alive_key(machine: str, plugin: str) -> str:
    return f"{machine_prefix(machine)}/alive/{chunk(plugin, 'plugin name')}"


def meta_key(machine: str) -> str:
    return f"{machine_prefix(machine)}/meta"


def tick_key(machine: str, side: str) -> str:
    """Lockstep: side 'fw' (firmware finished tick k) or 'plant' (plant sampled tick k)."""
    return f"{machine_prefix(machine)}/sim/tick/{chunk(side, 'side')}"


def can_key(machine: str, channel: str) -> str:
    """CAN frames carried over Zenoh (felfw.drivers.zenoh_can)."""
    return f"{machine_prefix(machine)}/can/{chunk(channel, 'CAN channel')}"


def parse_signal_key(key: str) -> tuple[str, str, str] | None:
    """'fel/demo/sig/theta1' -> ('demo', 'sig', 'theta1'); None if not a signal key."""
    parts = key.split("/")
    if len(parts) == 4 and parts[0] == PREFIX and parts[2] in ("sig", "cmd"):
        return parts[1], parts[2], parts[3]
    if len(parts) == 5 and parts[0] == PREFIX and parts[2] == "sim" and parts[3] == "truth":
        return parts[1], "truth", parts[4]
    return None
