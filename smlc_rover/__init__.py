"""smlc-rover: Sliding Mode Learning Control for lead-vehicle following on a rover.

Importing the package selects MAVLink 2 for pymavlink (it speaks MAVLink 1
unless MAVLINK20 is set before `pymavlink.mavutil` is first imported).
"""

import os

os.environ["MAVLINK20"] = "1"

__version__ = "0.1.0"
