"""`python -m sitl`: the same as `smlc-sitl`."""

from sitl.cli import entry

entry()
