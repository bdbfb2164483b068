"""Telemetry consumers: live terminal view, MCAP recorder, plots and a live Foxglove bridge."""
