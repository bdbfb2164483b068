"""Issue 12, the fuzz command: hostile frames at the service and the SITL, and its verdict
(the full 100 000-frame run is `smlc-rover fuzz`; its figures are in docs/hardening.md)."""

from __future__ import annotations

import json

from smlc_rover import cli
from smlc_rover.rig.fuzz import throttle_ok


def test_fuzz_summary_has_no_crash_and_no_throttle_outside_the_limits(capsys):
    assert cli.main(["fuzz", "--frames", "6000", "--seed", "3", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["frames"] == 6000 and summary["ok"]
    assert (summary["crashes"], summary["out_of_limits"]) == (0, 0)
    for part in ("service", "sitl"):
        kinds = summary[part]["kinds"]
        assert kinds["random"] and kinds["mutated"] and kinds["replayed"]
        assert summary[part]["throttle_commands"] > 0
    assert summary["service"]["counters"]["bad_data"] > 0


def test_the_throttle_check_can_fail():
    assert throttle_ok(1000, True) and throttle_ok(2**15 - 1, False)
    assert not throttle_ok(1001, True) and not throttle_ok(-1, False)


def test_too_few_frames_is_a_message(capsys):
    assert cli.main(["fuzz", "--frames", "5"]) == 2
    assert "fuzz --frames: at least 100" in capsys.readouterr().err
