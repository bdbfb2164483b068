"""The hardening tests reuse the service's scripted vehicle, the MAVLink tests' peers and the
SITL tests' running endpoint."""

import sys
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]
for helpers in ("service", "mavlink", "sitl"):
    if str(TESTS / helpers) not in sys.path:
        sys.path.insert(0, str(TESTS / helpers))

from signing_helpers import wall_clock  # noqa: E402, F401  (a fixture)
from sitl_helpers import start_sitl  # noqa: E402, F401  (a fixture)
