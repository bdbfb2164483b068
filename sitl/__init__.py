"""sitl: the rover's longitudinal dynamics and its lead vehicle, for simulation and SITL.

Importing the package selects MAVLink 2 for pymavlink, as smlc_rover does.
"""

import os

os.environ["MAVLINK20"] = "1"
