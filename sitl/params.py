"""A MAVLink parameter table: named values bound to live state, read-only or settable.

A setter raises ConfigError when it refuses a value; the table never holds copies,
so a changed parameter takes effect at once wherever the bound state is used.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

from smlc_rover.settings import ConfigError

MAX_NAME = 16


@dataclass(frozen=True)
class Param:
    """One parameter: name (<= 16 chars), getter, optional setter, int or float, inf allowed,
    and the range [low, high] a set value must lie in (inf itself only with allow_inf)."""

    name: str
    get: Callable[[], float]
    set: Callable[[float], None] | None = None
    integer: bool = False
    allow_inf: bool = False
    low: float = -math.inf
    high: float = math.inf

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= MAX_NAME or not self.name.isascii():
            raise ValueError(f"parameter name {self.name!r} must be 1..{MAX_NAME} ASCII chars")


class ParamTable:
    """Parameters in a fixed order, found by name or index."""

    def __init__(self, params: Iterable[Param]) -> None:
        self._params = list(params)
        self._index = {p.name: i for i, p in enumerate(self._params)}
        if len(self._index) != len(self._params):
            raise ValueError("duplicate parameter names")

    def __len__(self) -> int:
        return len(self._params)

    def __iter__(self) -> Iterator[Param]:
        return iter(self._params)

    def index(self, name: str) -> int | None:
        """The position of `name`, or None when there is no such parameter."""
        return self._index.get(name)

    def at(self, index: int) -> Param:
        """The parameter at `index`."""
        return self._params[index]

    def set(self, name: str, value: float) -> None:
        """Set `name` (rounded for integers); ConfigError if unknown, read-only or refused."""
        i = self.index(name)
        if i is None:
            raise ConfigError(f"{name}: no such parameter")
        param = self._params[i]
        if param.set is None:
            raise ConfigError(f"{name}: read-only")
        if math.isnan(value) or (math.isinf(value) and not param.allow_inf):
            raise ConfigError(f"{name}: {value} is not a valid value")
        if math.isfinite(value) and not param.low <= value <= param.high:
            raise ConfigError(f"{name}: {value:g} refused: must be in {param.low:g}..{param.high:g}")
        try:
            param.set(float(round(value)) if param.integer else float(value))
        except ConfigError as exc:
            raise ConfigError(f"{name}: {exc}") from None
