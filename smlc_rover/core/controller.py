"""The controller interface shared by SMLC and the baselines, and the factory that builds one."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

from smlc_rover.core.baselines import PID, SMC, PIDConfig, SMCConfig
from smlc_rover.core.smlc import SMLC, SMLCConfig
from smlc_rover.core.types import ControlOutput, Evaluation

ControllerKind = Literal["smlc", "pid", "smc"]


class Controller(Protocol):
    """One control law: error derivatives and dt in, a ControlOutput out (simple-pid style)."""

    u_max: float

    def step(self, derivatives: Sequence[float], dt: float, learn: bool = True) -> ControlOutput: ...

    def shift_output(self, delta: float) -> None: ...

    def evaluate(self, derivatives: Sequence[float], dt: float) -> Evaluation:
        """The command on `derivatives` from the current state, nothing learned."""
        ...

    def evaluate_tracking(self, derivatives: Sequence[float], dt: float, u: float) -> Evaluation:
        """Shift the output (`shift_output`) so that u_n on `derivatives` equals u, then evaluate:
        the command of a regime not in charge, whose u_n follows the command applied."""
        ...

    def learn(self, evaluation: Evaluation) -> ControlOutput:
        """Adapt from `evaluation`, the last made on the current state, and return its output:
        what step(derivatives, dt) on the evaluation's input gives, without evaluating again."""
        ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, data: dict[str, Any]) -> None: ...


@dataclass(frozen=True)
class ControllerConfig:
    """Which law to run and the parameters of each."""

    kind: ControllerKind = "smlc"
    smlc: SMLCConfig = field(default_factory=SMLCConfig)
    pid: PIDConfig = field(default_factory=PIDConfig)
    smc: SMCConfig = field(default_factory=SMCConfig)


def make_controller(config: ControllerConfig, u_max: float) -> Controller:
    """A fresh controller of the configured kind with actuator full scale u_max."""
    if config.kind == "smlc":
        return SMLC(config.smlc, u_max)
    if config.kind == "pid":
        return PID(config.pid, u_max)
    return SMC(config.smc, u_max)
