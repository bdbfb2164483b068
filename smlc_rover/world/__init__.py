"""Models of the world: plants, lead scenarios, sensor noise and disturbance, shared by the
offline simulator and the SITL (neither imports the other for them)."""
