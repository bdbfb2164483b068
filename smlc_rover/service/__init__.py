"""The controller service: its loop, states and failsafes, checkpoints, systemd notify."""
