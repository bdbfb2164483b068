"""sitl: the rover and its lead vehicle emulated as MAVLink systems (the world models of
smlc_rover.world behind MAVLink), for the service, ground stations and ArduPilot's JSON backend.

Importing the package selects MAVLink 2 for pymavlink, as smlc_rover does.
"""

import os

os.environ["MAVLINK20"] = "1"
