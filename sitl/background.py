"""An endpoint run in a daemon thread, keeping what its `run` raised (for fuzzers and tests)."""

from __future__ import annotations

import threading

from sitl.endpoint import Endpoint


def run_in_thread(
    endpoint: Endpoint, name: str = "sitl-endpoint"
) -> tuple[threading.Thread, list[BaseException]]:
    """Start `endpoint.run()` in a daemon thread; the list fills with what it raised, if it did."""
    errors: list[BaseException] = []

    def run() -> None:
        try:
            endpoint.run()
        except BaseException as exc:  # the caller decides: a fuzzer counts it, a test asserts
            errors.append(exc)

    thread = threading.Thread(target=run, name=name, daemon=True)
    thread.start()
    return thread, errors
