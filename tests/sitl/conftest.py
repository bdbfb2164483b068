"""Fixtures of the sitl tests (helpers live in sitl_helpers.py)."""

from sitl_helpers import start_sitl  # noqa: F401
