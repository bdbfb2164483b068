"""The cyclic collector while the service runs: start-up objects frozen, released at stop."""

import gc

from service_helpers import running_service


def test_start_up_objects_are_frozen_while_the_loop_runs_and_released_when_it_stops():
    with running_service() as rig:
        assert rig.service.started.wait(10.0), "the service did not start"
        assert gc.get_freeze_count() > 0
        rig.service.stop()
        rig.thread.join(timeout=10.0)
        assert not rig.thread.is_alive()
        assert gc.get_freeze_count() == 0
