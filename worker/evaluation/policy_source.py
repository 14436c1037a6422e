"""A policy as the episode loop's intent source: chunked joint commands, one knot per tick.

Study semantics (Diffusion Policy): the source keeps the last To observations; when the current
chunk's window is spent it asks the policy for a chunk of H actions and then emits rows
[To-1 : To-1+Ta] one per tick as `JointIntent`s. The loop runs with tick_s = 1 / policy_hz, so
every tick is one knot period and the robot interpolates from the previous command (first-order
hold). Inference happens inside `next`, between ticks: the sim is paused while the policy
thinks.

Observations come in through `observe` (the harness takes one after every tick: the order is
apply a_k, observe o_{k+1}). Only the last To observations of a window feed the next
prediction, so only those need images (`wants_images`).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

import numpy as np

from worker.episode.intent import JointIntent
from worker.episode.sources import IntentSource, TickContext
from worker.evaluation.execution import Execution
from worker.evaluation.interface import Obs, Policy

ChunkHook = Callable[[Obs, np.ndarray, float], None]  # (latest obs, actions (H, 16), infer s)


class NonFiniteChunk(RuntimeError):
    """The policy predicted a chunk with NaN or inf entries: nothing of it is executed."""


class PolicySource(IntentSource):
    def __init__(
        self,
        policy: Policy,
        on_chunk: ChunkHook | None = None,
        before_predict: Callable[[], None] | None = None,
        execution: Execution | None = None,
    ) -> None:
        """on_chunk: called with every chunk (float64, shape checked) and the observation it was
        predicted from, before any row of it runs;
        before_predict: called before every prediction (a cancellation check may raise);
        execution: turns the chunk's window into the commands (projection) and is told which
        row runs (default: the window's rows as predicted)."""
        self.policy = policy
        self.execution = execution
        To, Ta = policy.n_obs_steps, policy.n_action_steps
        self.window = slice(To - 1, To - 1 + Ta)
        self.history: deque[Obs] = deque(maxlen=To)
        self.on_chunk = on_chunk
        self.before_predict = before_predict
        self.infer_s = 0.0
        self._rows = np.zeros((0, 16))
        self._j = 0  # rows of the current window already emitted

    def observe(self, obs: Obs) -> None:
        """The observation after the last tick (the first one fills the whole history)."""
        if not self.history:
            self.history.extend([obs] * self.history.maxlen)
        else:
            self.history.append(obs)

    @property
    def wants_images(self) -> bool:
        """The observation after the row just emitted feeds the next prediction."""
        p = self.policy
        return self._j - 1 >= p.n_action_steps - p.n_obs_steps

    def next(self, ctx: TickContext) -> JointIntent:
        if self._j >= len(self._rows):
            self._predict()
        a = self._rows[self._j]
        if self.execution is not None:
            self.execution.select(self._j)
        self._j += 1
        return JointIntent(a[:14], a[14:], phase="policy")

    def _predict(self) -> None:
        p = self.policy
        if self.before_predict is not None:
            self.before_predict()
        t0 = time.perf_counter()
        chunk = p.predict(list(self.history))
        dt = time.perf_counter() - t0
        self.infer_s += dt
        a = np.asarray(chunk.actions, dtype=np.float64)
        if a.shape != (p.horizon, 16):
            raise ValueError(f"{p.name}: chunk must be ({p.horizon}, 16), got {a.shape}")
        last = self.history[-1]
        t_last = float(last["t"])
        if abs(float(chunk.t_obs) - t_last) > 1e-9:
            raise ValueError(f"{p.name}: chunk for t={chunk.t_obs}, observed t={t_last}")
        if self.on_chunk is not None:
            self.on_chunk(last, a, dt)
        if not np.all(np.isfinite(a)):
            raise NonFiniteChunk(f"{p.name}: non-finite action at t={t_last}")
        if self.execution is not None:
            self._rows, _ = self.execution.chunk(last, a, self.window)
        else:
            self._rows = a[self.window]
        self._j = 0
