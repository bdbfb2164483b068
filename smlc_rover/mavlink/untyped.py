"""Names for pymavlink's objects in type annotations: pymavlink has no type hints or stubs,
so to the type checker its messages and codecs are Any."""

from typing import Any, TypeAlias

Message: TypeAlias = Any
"""A decoded or encodable MAVLink message (pymavlink's MAVLink_message)."""
Codec: TypeAlias = Any
"""pymavlink's MAVLink encoder/parser object (mavlink.MAVLink)."""
