"""An emulated MAVLink system (the vehicle or the lead): identity, streams, parameters, commands.

`CommandContext` is all a command may touch of the running endpoint.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

from sitl.mavlink_out import Builder, Message
from sitl.params import ParamTable
from sitl.streams import StreamSet

if TYPE_CHECKING:
    from sitl.autopilot import Autopilot
    from sitl.mavlink_out import View


class CommandContext(Protocol):
    """What commands use of the running endpoint: the autopilot (arming, modes), simulation
    time (stream intervals) and this period's view (the messages a command answers with)."""

    @property
    def autopilot(self) -> Autopilot: ...

    @property
    def t(self) -> float: ...

    def view(self) -> View: ...


CommandResult = tuple[int, list[Message]]
Command = Callable[[CommandContext, "EmulatedSystem", tuple[float, ...]], CommandResult]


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
