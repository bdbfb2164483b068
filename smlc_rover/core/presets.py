"""Controller settings for a vehicle following with a time headway (the service's defaults).

With h > 0 the spacing error e = gap - d0 - h v has relative degree 2 in the throttle
(speed is two integrations from it; the speed error of cruise too), so the surface is
first order, s = e' + lambda e (n = 2): with the paper's n = 3, s would carry -h * jerk,
which the throttle moves within one step, and the loop chatters. The larger k(0) and
alpha(0) give the braking authority a hard-stopping lead needs; the paper's k(0) = 1,
alpha(0) = 3 suit its gentle Scenario 1 only.
"""

from __future__ import annotations

from smlc_rover.core.baselines import SMCConfig
from smlc_rover.core.controller import ControllerConfig
from smlc_rover.core.smlc import SMLCConfig

HEADWAY_SMLC = {"order": 2, "k0": 5.0, "alpha0": 10.0}
HEADWAY_SMC = {"order": 2, "k0": 5.0}


def headway_controller() -> ControllerConfig:
    """ControllerConfig with the headway settings for smlc and smc."""
    return ControllerConfig(smlc=SMLCConfig(**HEADWAY_SMLC), smc=SMCConfig(**HEADWAY_SMC))
