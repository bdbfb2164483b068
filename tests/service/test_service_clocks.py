"""The service's clocks: the vehicle's follows the newest stamp only; the companion's ignores it."""

import time

from smlc_rover.service.clocks import MonotonicClock, VehicleClock


def test_the_vehicle_clock_follows_the_newest_stamp_and_never_goes_back():
    clock = VehicleClock()
    assert clock() == 0.0
    for stamp, expected in ((0.01, 0.01), (0.03, 0.03), (0.02, 0.03), (1.5, 1.5)):
        clock.observe(stamp)
        assert clock() == expected


def test_the_monotonic_clock_ignores_vehicle_stamps():
    clock = MonotonicClock()
    before = time.monotonic()
    clock.observe(1e9)
    assert before <= clock() <= time.monotonic()
