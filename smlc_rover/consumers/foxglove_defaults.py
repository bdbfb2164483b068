"""The Foxglove bridge's defaults, apart from the bridge so the command line loads no SDK to show them."""

HOST = "127.0.0.1"  # this machine only
PORT = 8765  # Foxglove's usual WebSocket port
REPLAY_EVENTS = 1000  # events of a vehicle's current run kept to send each new subscriber
BACKLOG = 4096  # messages buffered per client before the SDK drops its oldest
GRACE_S = 0.5  # a new vehicle's payloads held this long so connected clients subscribe first
