"""An emulated MAVLink system (the vehicle or the lead): identity, streams, parameters, commands."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from sitl.mavlink_out import Builder, Message
from sitl.params import ParamTable
from sitl.streams import StreamSet

if TYPE_CHECKING:
    from sitl.endpoint import Endpoint

CommandResult = tuple[int, list[Message]]
Command = Callable[["Endpoint", "EmulatedSystem", tuple[float, ...]], CommandResult]


@dataclass
class EmulatedSystem:
    """What one system id answers: its streams, messages on request, parameters and commands.

    `sensed` names the streams withheld while the lead sensor drops out.
    """

    sysid: int
    compid: int
    streams: StreamSet
    builders: dict[str, Builder]
    params: ParamTable
    commands: dict[int, Command]
    sensed: frozenset[str] = field(default_factory=frozenset)
