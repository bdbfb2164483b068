"""COMMAND_LONG / COMMAND_INT implementations: each returns a MAV_RESULT and messages to follow.

The endpoint acknowledges every command; one that a system does not list here is
answered MAV_RESULT_UNSUPPORTED. A command sees the endpoint only as a CommandContext.
"""

from __future__ import annotations

from sitl.mavlink_out import autopilot_version, home_position, mavlink, message_name
from sitl.system import Command, CommandContext, CommandResult, EmulatedSystem

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
FAILED = mavlink.MAV_RESULT_FAILED


def arm_disarm(ctx: CommandContext, system: EmulatedSystem, p: tuple[float, ...]) -> CommandResult:
    """MAV_CMD_COMPONENT_ARM_DISARM: param1 1 arms, 0 disarms."""
    if p[0] not in (0.0, 1.0):
        return DENIED, []
    ctx.autopilot.set_armed(p[0] == 1.0)
    return ACCEPTED, []


def do_set_mode(ctx: CommandContext, system: EmulatedSystem, p: tuple[float, ...]) -> CommandResult:
    """MAV_CMD_DO_SET_MODE: param2 is the ArduPilot Rover custom mode."""
    return (ACCEPTED if ctx.autopilot.set_mode(int(p[1])) else FAILED), []


def _stream_name(system: EmulatedSystem, msg_id: float) -> str | None:
    name = message_name(int(msg_id))
    return name if name is not None and name in system.streams else None


def set_message_interval(ctx: CommandContext, system: EmulatedSystem, p: tuple[float, ...]) -> CommandResult:
    """MAV_CMD_SET_MESSAGE_INTERVAL: param1 message id, param2 interval us (-1 off, 0 default)."""
    name = _stream_name(system, p[0])
    if name is None:
        return DENIED, []
    system.streams.set_interval_us(name, p[1], ctx.t)
    return ACCEPTED, []


def get_message_interval(ctx: CommandContext, system: EmulatedSystem, p: tuple[float, ...]) -> CommandResult:
    """MAV_CMD_GET_MESSAGE_INTERVAL: answered with MESSAGE_INTERVAL."""
    name = _stream_name(system, p[0])
    if name is None:
        return DENIED, []
    reply = mavlink.MAVLink_message_interval_message(int(p[0]), system.streams.interval_us(name))
    return ACCEPTED, [reply]


def request_message(ctx: CommandContext, system: EmulatedSystem, p: tuple[float, ...]) -> CommandResult:
    """MAV_CMD_REQUEST_MESSAGE: param1 message id; any stream message or AUTOPILOT_VERSION."""
    name = message_name(int(p[0]))
    builder = system.builders.get(name) if name is not None else None
    if builder is None:
        return DENIED, []
    return ACCEPTED, [builder(ctx.view())]


def autopilot_capabilities(
    ctx: CommandContext, system: EmulatedSystem, p: tuple[float, ...]
) -> CommandResult:
    """MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES (deprecated, still sent by ground stations)."""
    return ACCEPTED, [autopilot_version(ctx.view())]


def get_home_position(ctx: CommandContext, system: EmulatedSystem, p: tuple[float, ...]) -> CommandResult:
    """MAV_CMD_GET_HOME_POSITION (deprecated, still sent by ground stations)."""
    return ACCEPTED, [home_position(ctx.view())]


COMMON_COMMANDS: dict[int, Command] = {
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: set_message_interval,
    mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: get_message_interval,
    mavlink.MAV_CMD_REQUEST_MESSAGE: request_message,
}
VEHICLE_COMMANDS: dict[int, Command] = {
    **COMMON_COMMANDS,
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: arm_disarm,
    mavlink.MAV_CMD_DO_SET_MODE: do_set_mode,
    mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: autopilot_capabilities,
    mavlink.MAV_CMD_GET_HOME_POSITION: get_home_position,
}
