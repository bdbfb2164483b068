"""Fixtures of the sitl tests (helpers live in sitl_helpers.py and ardupilot_peer.py)."""

from ardupilot_peer import start_json  # noqa: F401
from signing_helpers import wall_clock  # noqa: F401
from sitl_helpers import start_sitl  # noqa: F401
