"""Issue 12, config and checkpoints: every guard finite and in range, named when refused."""

from __future__ import annotations

import logging

import pytest

from smlc_rover.service.checkpoint import save_checkpoint
from smlc_rover.service.config import load_service_config
from smlc_rover.service.loop import ControlService
from smlc_rover.settings import ConfigError


@pytest.mark.parametrize(
    "key",
    [
        "failsafe.state_timeout",
        "failsafe.heartbeat_timeout",
        "failsafe.lead_timeout",
        "failsafe.position_jump",
        "failsafe.delivery_timeout",
        "controller.smlc.k_max",
        "control.slew_rate",
        "actuator.u_max",
        "limits.max_speed",
        "cruise.follow_range",
    ],
)
def test_an_infinite_guard_is_refused_by_name(key):
    with pytest.raises(ConfigError, match=rf"^{key}: must be finite"):
        load_service_config(None, [f"{key}=inf"])


@pytest.mark.parametrize("key", ["max_speed", "max_accel", "max_position", "max_yaw_rate_deg"])
def test_a_limit_still_set_under_mavlink_is_refused_naming_its_new_key(key, tmp_path):
    old = tmp_path / "old.toml"
    old.write_text(f"[mavlink]\n{key} = 10.0\n")
    for path, overrides in ((old, []), (None, [f"mavlink.{key}=10.0"])):
        with pytest.raises(ConfigError, match=rf"^mavlink\.{key}: moved to limits\.{key}; set it there$"):
            load_service_config(path, overrides)
    assert getattr(load_service_config(None, [f"limits.{key}=10.0"]).limits, key) == 10.0


@pytest.mark.parametrize(
    "override, message",
    [
        ("actuator.u_max=1e-300", r"actuator.u_max: must be finite and in 0.001..1e\+06 N"),
        ("failsafe.recovery_steps=1e23", "failsafe.recovery_steps: expected an integer"),
        (
            "failsafe.recovery_steps=100000000000000000000000",
            "failsafe.recovery_steps: must be finite and in 1..100000 steps",
        ),
        ("controller.smlc.alpha_max=1e308", "controller.smlc.alpha_max: must be finite and in"),
        ("failsafe.delivery_timeout=0.005", "failsafe.delivery_timeout: must be at least two"),
        (
            "failsafe.heartbeat_timeout=0.1",
            r"failsafe.heartbeat_timeout: must be finite and in 2..60 s \(two 1 Hz",
        ),
        (
            "mavlink.peer_release_timeout=1",
            r"mavlink.peer_release_timeout: must be 0 \(never\) or longer than",
        ),
    ],
)
def test_values_beyond_the_physical_range_are_refused_by_name(override, message):
    with pytest.raises(ConfigError, match=message):
        load_service_config(None, [override])


def test_a_checkpoint_beyond_the_caps_is_refused_with_the_reason(tmp_path, caplog):
    path = tmp_path / "learned.json"
    overrides = [f"checkpoint.path={str(path)!r}", "telemetry.enabled=false"]
    service = ControlService(load_service_config(None, overrides))
    states = service.learned_states()
    initial = states["follow"]["k"]
    states["follow"]["k"] = states["follow"]["alpha"] = 1e308
    save_checkpoint(path, service.config.learning_fingerprint(), states)
    with caplog.at_level(logging.ERROR, logger="smlc_rover.service"):
        warm = ControlService(load_service_config(None, overrides))
    assert (
        "warm start refused: SMLC state outside the configured caps: k = 1e+308 not in "
        "0..k_max 20" in caplog.text
    )
    assert warm.counters["checkpoint_refused"] == 1
    assert warm.acc.controllers["follow"].state.k == initial


@pytest.mark.parametrize(
    "overrides, keys",
    [
        ([], []),
        (["control.trigger='lockstep'"], ["control.trigger"]),
        (["spacing.headway=0", "spacing.standstill=0"], ["spacing.headway and spacing.standstill"]),
        (["spacing.headway=0"], []),
    ],
)
def test_risky_but_valid_settings_are_warned_of_by_name(overrides, keys):
    warnings = load_service_config(None, overrides).warnings()
    assert [w.split(" are both 0")[0].split(" = ")[0] for w in warnings] == keys
