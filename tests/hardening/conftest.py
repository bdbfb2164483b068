"""The hardening tests reuse the service's scripted vehicle and the MAVLink tests' peers."""

import sys
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]
for helpers in ("service", "mavlink"):
    if str(TESTS / helpers) not in sys.path:
        sys.path.insert(0, str(TESTS / helpers))
