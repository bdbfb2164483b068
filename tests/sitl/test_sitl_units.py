"""Pure pieces of the emulator: config, world, autopilot, streams, windows, parameters."""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib
from dataclasses import fields
from pathlib import Path

import pytest

from sitl.autopilot import HOLD, MANUAL, Autopilot, manual_z_to_throttle, pwm_to_throttle
from sitl.command_handlers import VEHICLE_COMMANDS
from sitl.config import FaultConfig, LeadRates, SitlConfig, VehicleConfig, VehicleRates, load_config
from sitl.counters import InputCounters
from sitl.faults import SensorFaults, Windows
from sitl.handlers import Handlers, InputPolicy, rc_throttle
from sitl.mavlink_out import LEAD_STREAMS, VEHICLE_STREAMS, mavlink
from sitl.params import Param, ParamTable
from sitl.streams import StreamSet
from sitl.system import EmulatedSystem
from sitl.world import World
from smlc_rover.settings import ConfigError, to_mapping
from smlc_rover.world.disturbance import Disturbance
from smlc_rover.world.noise import SnrNoise
from smlc_rover.world.scenarios import PaperLead

ROOT = Path(__file__).resolve().parents[2]


def make_world(seed: int = 0, snr: float | None = None, faults: FaultConfig | None = None) -> World:
    return World(
        VehicleConfig(),
        Disturbance(),
        PaperLead(),
        (0.0, 0.0, 0.0),
        SnrNoise(snr, seed),
        SensorFaults(faults or FaultConfig()),
        0.01,
    )


def test_shipped_config_equals_embedded_defaults_and_lists_every_key() -> None:
    assert load_config(ROOT / "config" / "sitl.toml") == SitlConfig()

    def keys(table: dict, prefix: str = "") -> set[str]:
        return {
            name
            for key, value in table.items()
            for name in (keys(value, f"{prefix}{key}.") if isinstance(value, dict) else {prefix + key})
        }

    shipped = tomllib.loads((ROOT / "config" / "sitl.toml").read_text())
    assert keys(to_mapping(SitlConfig())) == keys(shipped)


def test_overrides_and_errors_name_the_key() -> None:
    config = load_config(None, ["vehicle.mass=12", "faults.outages=[[1, 2]]"])
    assert config.vehicle.mass == 12.0 and config.faults.outages == ((1.0, 2.0),)
    with pytest.raises(ConfigError, match="vehicle.mass"):
        load_config(None, ["vehicle.mass=-1"])
    with pytest.raises(ConfigError, match="clock.nope"):
        load_config(None, ["clock.nope=1"])


def test_rate_fields_are_the_streams_in_order() -> None:
    assert [f.name.upper() for f in fields(VehicleRates)] == list(VEHICLE_STREAMS)
    assert [f.name.upper() for f in fields(LeadRates)] == list(LEAD_STREAMS)
    assert list(VEHICLE_STREAMS)[-1] == "LOCAL_POSITION_NED"


def test_help_and_print_config_run() -> None:
    out = subprocess.run([sys.executable, "-m", "sitl", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "--lockstep" in out.stdout and "SIM_MASS" in out.stdout
    out = subprocess.run(
        [sys.executable, "-m", "sitl", "--print-config", "--set", "vehicle.mass=-3"],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2 and "vehicle.mass" in out.stderr


def test_world_is_deterministic_per_seed() -> None:
    def run(seed: int) -> list[tuple[float, ...]]:
        world = make_world(seed, snr=30.0)
        return [world.step(0.3).ego_measured for _ in range(200)]

    assert run(4) == run(4)
    assert run(4) != run(5)


def test_throttle_accelerates_and_hold_brakes_to_a_standstill() -> None:
    world = make_world()
    for _ in range(300):
        world.step(1.0)
    assert world.sample.ego[1] > 1.0
    for _ in range(1500):
        world.step(0.0, braking=True)
    x = world.sample.ego[0]
    for _ in range(200):
        world.step(0.0, braking=True)
    assert world.sample.ego[1] == 0.0 and world.sample.ego[0] == x


def test_mass_change_takes_effect_at_once() -> None:
    light, heavy = make_world(), make_world()
    heavy.set_vehicle(VehicleConfig(mass=18.0))
    for _ in range(100):
        light.step(1.0)
        heavy.step(1.0)
    assert heavy.sample.ego[1] < light.sample.ego[1]


def test_sensor_faults_nan_and_dropout() -> None:
    faults = FaultConfig(nan_sensor="speed", nan_windows=((0.5, 1.0),), lead_dropouts=((0.2, 0.3),))
    world = make_world(faults=faults)
    samples = [world.step(0.1) for _ in range(120)]
    by_t = {round(s.t, 2): s for s in samples}
    assert math.isnan(by_t[0.6].ego_measured[1]) and not math.isnan(by_t[0.6].ego_measured[0])
    assert not math.isnan(by_t[1.0].ego_measured[1])
    assert not by_t[0.25].lead_visible and by_t[0.3].lead_visible


@pytest.mark.parametrize("mode", ["zero", "frozen"])
def test_a_stuck_accelerometer_reads_zero_or_its_value_at_the_window_start_then_recovers(mode) -> None:
    faults = SensorFaults(FaultConfig(stuck_accel=mode, stuck_accel_windows=((1.0, 2.0),)))
    assert faults.reported_accel(0.99, 0.3) is None
    first = faults.reported_accel(1.0, 0.3)
    assert first == (0.0 if mode == "zero" else 0.3)
    assert faults.reported_accel(1.5, -1.7) == first  # valid, finite, and stuck
    assert faults.reported_accel(2.0, -1.7) is None
    assert faults.reported_accel(2.5, 0.0) is None


def test_the_stuck_accelerometer_options_map_to_their_keys() -> None:
    from sitl.cli import build_parser, overrides_of

    args = build_parser().parse_args(["--stuck-accel", "frozen", "--stuck-accel-window", "16:32"])
    assert 'faults.stuck_accel="frozen"' in overrides_of(args)
    assert "faults.stuck_accel_windows=[[16.0, 32.0]]" in overrides_of(args)
    assert FaultConfig().stuck_accel == "none"
    with pytest.raises(ConfigError, match="stuck_accel_windows"):
        FaultConfig(stuck_accel_windows=((2.0, 1.0),))


def test_autopilot_throttle_rules_and_timeout() -> None:
    ap = Autopilot(override_timeout=0.5)
    assert not ap.throttle_input(0.5, 0.0)  # disarmed
    ap.set_armed(True)
    assert ap.throttle_input(0.5, 0.0) and ap.output(0.4) == (0.5, False)
    assert ap.output(0.6) == (0.0, False) and "timed out" in ap.events[-1]
    ap.set_mode(HOLD)
    assert not ap.throttle_input(0.5, 1.0) and ap.output(1.0) == (0.0, True)
    assert not ap.set_mode(7) and ap.mode == HOLD
    ap.set_mode(MANUAL)
    ap.set_armed(False)
    assert ap.output(1.0) == (0.0, True)  # disarmed: braked to a stop, parked


class FakeEndpoint:
    """The handlers' whole view of an endpoint (HandlerContext): no world, links or clock."""

    def __init__(self) -> None:
        self.autopilot = Autopilot(override_timeout=3.0)
        self.t = 1.5
        self.sent: list[object] = []
        self.acknowledged: list[int] = []

    def view(self) -> object:
        raise AssertionError("no message here needs a view")

    def send(self, system: EmulatedSystem, msg: object, link: object = None) -> None:
        self.sent.append(msg)

    def statustext(self, text: str, severity: int = 0) -> None:
        self.sent.append(text)

    def acknowledge(self, link: object, time_boot_ms: int) -> None:
        self.acknowledged.append(time_boot_ms)


class OpenLink:
    """A link that admits everything (no socket)."""

    def admit(self, msg: object, proves: bool) -> bool:
        return True


def from_system(msg: object, sysid: int) -> object:
    """`msg` as received from system `sysid` (packed and parsed again)."""
    sender = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190)
    return mavlink.MAVLink(None).decode(bytearray(msg.pack(sender)))


def test_the_handlers_need_nothing_of_the_endpoint_beyond_their_context() -> None:
    ctx, counters = FakeEndpoint(), InputCounters()
    vehicle = EmulatedSystem(1, 1, StreamSet({}, 0.01), {}, ParamTable([]), VEHICLE_COMMANDS)
    handlers = Handlers(ctx, InputPolicy(255, True, 3), counters, [vehicle], vehicle)
    arm = mavlink.MAVLink_command_long_message(
        1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
    )
    handlers.handle(OpenLink(), from_system(arm, 255))
    assert ctx.autopilot.armed and ctx.sent[-1].result == mavlink.MAV_RESULT_ACCEPTED
    handlers.handle(OpenLink(), from_system(mavlink.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0), 7))
    assert counters.foreign == 1 and ctx.autopilot.override is None
    handlers.handle(OpenLink(), from_system(mavlink.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0), 255))
    assert ctx.autopilot.override == 0.5
    handlers.handle(OpenLink(), from_system(mavlink.MAVLink_system_time_message(0, 1500), 255))
    assert ctx.acknowledged == [1500] and handlers.gcs_heard


def test_throttle_mappings() -> None:
    assert [pwm_to_throttle(p) for p in (1000, 1500, 2000, 2500)] == [-1.0, 0.0, 1.0, 1.0]
    assert [manual_z_to_throttle(z) for z in (-1000, 0, 500)] == [-1.0, 0.0, 0.5]
    msg = mavlink.MAVLink_rc_channels_override_message(1, 1, *([65535] * 8), *([0] * 10))
    assert rc_throttle(msg, 3) == (False, None)  # ignored field
    msg.chan3_raw = 0
    assert rc_throttle(msg, 3) == (True, None)  # released
    msg.chan3_raw = 1750
    assert rc_throttle(msg, 3) == (True, 0.5)
    assert rc_throttle(msg, 10) == (False, None)
    msg.chan10_raw = 65534
    assert rc_throttle(msg, 10) == (True, None)


def test_streams_keep_the_mean_rate() -> None:
    streams = StreamSet({"A": 30.0, "B": 100.0, "C": 0.0, "D": 500.0}, 0.01)
    counts = {"A": 0, "B": 0, "C": 0, "D": 0}
    for k in range(1000):
        for name in streams.due(k * 0.01):
            counts[name] += 1
    assert counts == {"A": 300, "B": 1000, "C": 0, "D": 1000}
    streams.set_interval_us("A", 200_000, 10.0)
    assert streams.interval_us("A") == 200_000
    streams.set_interval_us("A", -1, 10.0)
    assert streams.interval_us("A") == -1
    streams.set_interval_us("A", 0, 10.0)
    assert streams.interval_us("A") == round(1e6 / 30.0)


def test_windows_add_and_end() -> None:
    w = Windows(((1.0, 2.0),))
    assert w.active(1.5) and not w.active(2.0) and w.remaining(1.5) == 0.5
    w.add(5.0, 1.0)
    assert w.active(5.5)
    w.add(5.5, 0.0)
    assert not w.active(5.6)


def test_param_table_refuses_bad_values() -> None:
    box = {"v": 1.0}
    table = ParamTable(
        [
            Param("A_FLOAT", lambda: box["v"], lambda v: box.update(v=v)),
            Param("A_RO", lambda: 3.0),
        ]
    )
    table.set("A_FLOAT", 2.5)
    assert box["v"] == 2.5 and table.index("A_RO") == 1 and len(table) == 2
    for name, value in (("A_RO", 1.0), ("NOPE", 1.0), ("A_FLOAT", math.nan), ("A_FLOAT", math.inf)):
        with pytest.raises(ConfigError, match=name):
            table.set(name, value)
    with pytest.raises(ValueError):
        Param("NAME_LONGER_THAN_16", lambda: 0.0)
