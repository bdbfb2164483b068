"""The SITL speaks MAVLink 2 on every link, and refuses to run when pymavlink speaks 1."""

from __future__ import annotations

import os
import subprocess
import sys

from sitl.config import load_config
from sitl.endpoint import Endpoint

OPEN_AFTER_PYMAVLINK = """
from pymavlink import mavutil  # before sitl: MAVLINK20 is not set yet
from sitl.config import load_config
from sitl.endpoint import Endpoint
from smlc_rover.settings import ConfigError
try:
    Endpoint(load_config(None, ['link.mavlink=["udpin:127.0.0.1:0"]']))
except ConfigError as exc:
    print(exc)
"""


def test_every_link_speaks_mavlink2():
    config = load_config(None, ['link.mavlink=["udpin:127.0.0.1:0", "udpout:127.0.0.1:9"]'])
    with Endpoint(config) as endpoint:
        assert [link.conn.WIRE_PROTOCOL_VERSION for link in endpoint.links] == ["2.0", "2.0"]


def test_pymavlink_imported_first_is_refused_naming_the_cause():
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
    out = subprocess.run(
        [sys.executable, "-c", OPEN_AFTER_PYMAVLINK], env=env, capture_output=True, text=True, timeout=60
    )
    refusal = "link.mavlink: cannot open udpin:127.0.0.1:0: pymavlink speaks MAVLink 1.0"
    assert out.stdout.startswith(refusal), out.stdout + out.stderr
