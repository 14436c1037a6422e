"""How a predicted chunk becomes robot commands, and what the commands and forces were.

Modes (the `execution` evaluation option):
  plain    the predicted rows are the commands (Diffusion Policy as trained);
  project  held knots are projected onto the constraint (projection.py), optionally also every
           physics-rate command of the first-order hold between knots (`interpolation`);
  guide    the policy's sampler is guided toward the constraint (worker/policy/guidance.py);
           the commands are then executed as in plain.

Held knots: the chunk was predicted from an observation where both grippers hold the box
(`HoldRule`, decided once per knot by the harness: `OBS_HELD`), and the knot's own predicted
gripper commands are both closed (>= min_grip), so a predicted release is left alone.
X_LR_ref is X_LR of the measured joints of that observation.

`Execution` is also the env's per-physics-step hook (`StepHook`): it projects the interpolated
target when asked, measures the executed command's relative-pose error against X_LR_ref
(every physics step of a held segment; the knot's row is the segment's maximum) and feeds the
internal-force meter. Reading a command and contact forces changes nothing, so in plain mode
the rollout stays bit-identical to one without the hook.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np

from control.vocab import OBS_JOINTS
from worker.evaluation.internal_force import ForceMeter
from worker.evaluation.projection import ProjectionConfig, Projector
from worker.policy.guidance import GuidanceConfig
from worker.robot import fastse3
from worker.robot.kinematics import fk_chain
from worker.robot.model import X_7G, X_WB
from worker.sim.scene import Scene

Mode = Literal["plain", "project", "guide"]
MODES: tuple[str, ...] = ("plain", "project", "guide")
OBS_HELD = "held"  # set on every observation by the harness: both grippers hold the box


@dataclass(frozen=True)
class ExecutionConfig:
    mode: Mode = "plain"
    projection: ProjectionConfig = field(default_factory=ProjectionConfig)
    guide: GuidanceConfig = field(default_factory=GuidanceConfig)  # the policy applies it
    min_grip: float = 0.5  # a knot's predicted grips must both be >= this to count as held

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode: one of {MODES}, got {self.mode!r}")

    def describe(self) -> dict:
        """The options that matter for this mode (JSON)."""
        out: dict = {"mode": self.mode}
        if self.mode == "project":
            out["projection"] = asdict(self.projection)
        if self.mode == "guide":
            out["guide"] = asdict(self.guide)
        return out


_T_WB = tuple(fastse3.from_matrix(X) for X in X_WB)
_T_7G = fastse3.from_matrix(X_7G)


def _T_LR(q: np.ndarray) -> fastse3.T12:
    """X_LR of a 14-joint command as a 12-tuple (floats: this runs at physics rate)."""
    ql, qr = [float(v) for v in q[:7]], [float(v) for v in q[7:14]]
    T_l = fastse3.compose(_T_WB[0], fastse3.compose(fk_chain(ql)[:12], _T_7G))
    T_r = fastse3.compose(_T_WB[1], fastse3.compose(fk_chain(qr)[:12], _T_7G))
    return fastse3.inv_compose(T_l, T_r)


class Execution:
    """One trial's chunk shaping, executed-command error and internal-force metering."""

    def __init__(self, cfg: ExecutionConfig, scene: Scene) -> None:
        self.cfg = cfg
        self.projector = Projector(cfg.projection) if cfg.mode == "project" else None
        self.meter = ForceMeter(scene)
        self._X_ref: np.ndarray | None = None
        self._T_ref: fastse3.T12 | None = None
        self._held_rows = np.zeros(0, dtype=bool)
        self._row_held = False
        self._seg = [0.0, 0.0]  # max executed-command error of the segment (m, rad)
        self._seg_any = False
        self.projected = {"knot": 0, "interpolated": 0}
        self.fallbacks: dict[str, Counter[str]] = {"knot": Counter(), "interpolated": Counter()}

    def _project(self, q14: np.ndarray, where: str) -> np.ndarray:
        q, why = self.projector.project(q14, self._X_ref)
        if why is None:
            self.projected[where] += 1
        else:
            self.fallbacks[where][why] += 1
        return q

    # -- chunks ---------------------------------------------------------------------------------
    def chunk(self, last: dict, a: np.ndarray, window: slice) -> tuple[np.ndarray, np.ndarray]:
        """The rows to execute (the window of `a`, projected where held) and the held mask of
        all H rows (False everywhere when the chunk's observation was not held)."""
        H = len(a)
        held = np.zeros(H, dtype=bool)
        if bool(last.get(OBS_HELD, False)):
            held = np.all(a[:, 14:16] >= self.cfg.min_grip, axis=1)
            self._X_ref = Projector.reference(np.asarray(last[OBS_JOINTS], dtype=np.float64))
            self._T_ref = fastse3.from_matrix(self._X_ref)
        rows = np.array(a[window], dtype=np.float64)
        self._held_rows = held[window].copy()
        if self.projector is not None:
            for i in np.flatnonzero(self._held_rows):
                rows[i, :14] = self._project(rows[i, :14], "knot")
        return rows, held

    def select(self, j: int) -> None:
        """Row j of the current window is the command about to run."""
        self._row_held = bool(self._held_rows[j])

    # -- StepHook (worker/sim/env.py) ------------------------------------------------------------
    def target(self, q14: np.ndarray, alpha: float) -> np.ndarray:
        if not self._row_held:
            return q14
        p = self.projector
        if p is not None and p.cfg.interpolation and alpha < 1.0:
            q14 = self._project(q14, "interpolated")
        e_p, e_r = fastse3.pose_error(self._T_ref, _T_LR(q14))
        self._seg = [max(self._seg[0], e_p), max(self._seg[1], e_r)]
        self._seg_any = True
        return q14

    def stepped(self) -> None:
        self.meter.stepped()

    # -- per knot ---------------------------------------------------------------------------------
    def knot(self) -> tuple[np.ndarray, np.ndarray]:
        """(executed-command error (2,) m, rad: NaN outside held segments; internal-force
        row (`internal_force.COLUMNS`)) of the segment that just ended."""
        err = np.array(self._seg) if self._seg_any else np.full(2, np.nan)
        self._seg, self._seg_any = [0.0, 0.0], False
        return err, self.meter.segment()

    def projection_stats(self) -> dict:
        """Projected and fallen-back commands, knots and interpolated ones, with reasons."""
        return {
            w: {"projected": self.projected[w], "fallback": int(sum(self.fallbacks[w].values())),
                "reasons": dict(self.fallbacks[w])}
            for w in ("knot", "interpolated")
        }  # fmt: skip
