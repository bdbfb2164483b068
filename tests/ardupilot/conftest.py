"""Fixtures of the tests that run the real ArduPilot Rover SITL (rig.py, truth_metrics.py)."""
