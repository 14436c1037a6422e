"""The intent-source interface, and the replayed sources: a planned teleop stream and a
joint-command stream."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from worker.episode.commander import CommandResult
from worker.episode.intent import AnyIntent, Intent, JointIntent
from worker.episode.stream import TeleopStream


@dataclass(frozen=True)
class TickContext:
    """What a source may look at when it is asked for the next tick.

    q: the joint command in force (14,), read-only; obs: the knot observation the recorder
    took at this tick's start (None when no knot was due or nothing records)."""

    t: float
    q: np.ndarray
    locked: bool
    control_arm: int | None
    obs: dict[str, np.ndarray] | None


class IntentSource(ABC):
    """Produces one intent per tick until it is `done` (a live source never is)."""

    @property
    def done(self) -> bool:
        return False

    @abstractmethod
    def next(self, ctx: TickContext) -> AnyIntent:
        """The intent for the tick that starts now."""

    def applied(self, intent: AnyIntent, result: CommandResult) -> AnyIntent:
        """The intent as the command carried it out, which the recorder stores. Sources with
        state (live references) resynchronise here with held arms and the lock."""
        return intent


class StreamSource(IntentSource):
    """A `TeleopStream` tick by tick (the scripted demonstrator's plan, edited or not)."""

    def __init__(self, stream: TeleopStream) -> None:
        self.stream = stream
        self.k = 0

    @property
    def done(self) -> bool:
        return self.k >= len(self.stream)

    def next(self, ctx: TickContext) -> Intent:
        self.k += 1
        return self.stream.intent(self.k - 1)


class JointCommandSource(IntentSource):
    """Joint commands q (N, 14) with grippers (N, 2), one row per tick: a recorded command
    stream replayed, or its perturbed version (worker.demos.perturb)."""

    def __init__(self, q: np.ndarray, grip: np.ndarray, t: Sequence[float] | None = None) -> None:
        self.q, self.grip, self.t = q, grip, t
        self.k = 0

    @property
    def done(self) -> bool:
        return self.k >= len(self.q)

    def next(self, ctx: TickContext) -> JointIntent:
        k = self.k
        self.k += 1
        return JointIntent(self.q[k], self.grip[k], t=None if self.t is None else float(self.t[k]))
