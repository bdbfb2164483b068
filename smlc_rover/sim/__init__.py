"""The offline simulator: closed-loop runs of the pure controller on the world models, their
metrics, comparisons and PID tuning (no MAVLink, no service)."""
