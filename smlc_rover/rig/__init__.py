"""The development rig: demo, benchmarks, soak and fuzzer, users of the service and the SITL
(never used by them)."""
