"""Episode outcome: I full success, II single-gripper success, III box drop, IV full failure.

`OutcomeMonitor` samples the scene during an episode (which fingers touch the box, the box pose,
whether the box touches the target board); `classify` turns that record into a verdict plus the
timestamps behind it, as a pure function so it can be tested on constructed records too.

Definitions (timestamps in seconds of simulated time):
- a gripper *holds* the box when both of its fingers touch it; contact flicker shorter than
  `debounce` is ignored;
- *lift*: first time the box centre is `lift_height` above its resting height while at least
  one gripper holds it;
- *placed*: at the end of the episode the box touches the target board, lies level (tilt below
  `max_tilt`) with its centre over the board, and it has been resting there since `t_placed`;
- *contact lost* (per gripper): first time after the lift, and before `t_placed`, that the
  gripper stops holding the box for longer than `debounce`.
Verdict: never lifted -> IV; lifted and placed -> I if neither gripper lost the box before
`t_placed`, else II; lifted and not placed -> III.
"""

from __future__ import annotations

import enum
from dataclasses import asdict, dataclass, field

import numpy as np

from worker.sim import layout


class Outcome(enum.IntEnum):
    FULL_SUCCESS = 1
    SINGLE_GRIPPER = 2
    BOX_DROP = 3
    FULL_FAILURE = 4

    @property
    def roman(self) -> str:
        return ("I", "II", "III", "IV")[self.value - 1]


@dataclass(frozen=True)
class OutcomeConfig:
    lift_height: float = 0.03
    debounce: float = 0.1
    max_tilt: float = np.deg2rad(10.0)
    board_margin: float = 0.01  # box centre may overhang the board's y edges by this much


@dataclass
class Verdict:
    outcome: Outcome
    reason: str
    t_lift: float | None = None
    t_placed: float | None = None
    t_contact_lost: list[float | None] = field(default_factory=lambda: [None, None])

    @property
    def success(self) -> bool:
        return self.outcome in (Outcome.FULL_SUCCESS, Outcome.SINGLE_GRIPPER)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["outcome"] = self.outcome.roman
        return d


@dataclass
class EpisodeRecord:
    """Samples of one episode: t (N,), holds (N, 2) bool, box_pose (N, 7), on_target (N,) bool."""

    t: np.ndarray
    holds: np.ndarray
    box_pose: np.ndarray
    on_target: np.ndarray


def _tilt(quat_xyzw: np.ndarray) -> np.ndarray:
    """Angle between the box z axis and W z, for (..., 4) quaternions."""
    x, y = quat_xyzw[..., 0], quat_xyzw[..., 1]
    cos_t = 1.0 - 2.0 * (x * x + y * y)
    return np.arccos(np.clip(cos_t, -1.0, 1.0))


def _debounced(flag: np.ndarray, t: np.ndarray, debounce: float) -> np.ndarray:
    """`flag` with False runs shorter than `debounce` filled in (True gaps are kept)."""
    out = flag.copy()
    n = len(flag)
    i = 0
    while i < n:
        if not flag[i]:
            j = i
            while j < n and not flag[j]:
                j += 1
            short = (t[j - 1] - t[i]) < debounce and i > 0 and j < n
            if short:
                out[i:j] = True
            i = j
        else:
            i += 1
    return out


def classify(rec: EpisodeRecord, cfg: OutcomeConfig | None = None) -> Verdict:
    cfg = cfg or OutcomeConfig()
    t = rec.t
    holds = np.column_stack([_debounced(rec.holds[:, a], t, cfg.debounce) for a in (0, 1)])
    z = rec.box_pose[:, 2]
    lifted = (z > layout.BOX_HALF_Z + cfg.lift_height) & holds.any(axis=1)
    if not lifted.any():
        return Verdict(Outcome.FULL_FAILURE, "box never lifted")
    i_lift = int(np.argmax(lifted))
    t_lift = float(t[i_lift])

    bx, by, _ = layout.SHELF_BOARD
    top = layout.target_top()
    resting = (
        rec.on_target.astype(bool)
        & (_tilt(rec.box_pose[:, 3:]) < cfg.max_tilt)
        & (np.abs(rec.box_pose[:, 0]) < bx / 2)
        & (np.abs(rec.box_pose[:, 1] - layout.SHELF_Y) < by / 2 + cfg.board_margin)
        & (np.abs(z - (top + layout.BOX_HALF_Z)) < 0.01)
    )
    placed = bool(resting[-1])
    t_placed = None
    i_placed = len(t)
    if placed:
        not_resting = np.flatnonzero(~resting)
        i_placed = int(not_resting[-1] + 1) if len(not_resting) else 0
        t_placed = float(t[i_placed])

    lost: list[float | None] = [None, None]
    for a in (0, 1):
        gone = np.flatnonzero(~holds[i_lift:i_placed, a])
        if len(gone):
            lost[a] = float(t[i_lift + gone[0]])
    names = ("left", "right")
    if not placed:
        who = [names[a] for a in (0, 1) if lost[a] is not None]
        why = f"lifted at {t_lift:.2f} s, not on the target shelf at the end"
        if who:
            why += "; contact lost by " + ", ".join(who)
        return Verdict(Outcome.BOX_DROP, why, t_lift, None, lost)
    if lost[0] is None and lost[1] is None:
        return Verdict(Outcome.FULL_SUCCESS, "carried by both grippers and placed", t_lift,
                       t_placed, lost)  # fmt: skip
    who = ", ".join(names[a] for a in (0, 1) if lost[a] is not None)
    return Verdict(Outcome.SINGLE_GRIPPER, f"placed, but {who} lost the box on the way", t_lift,
                   t_placed, lost)  # fmt: skip


class OutcomeMonitor:
    """Collects an `EpisodeRecord` from a live scene (call `sample` every few physics steps)."""

    def __init__(self, scene) -> None:  # scene: worker.sim.scene.Scene
        self.scene = scene
        self._t: list[float] = []
        self._holds: list[np.ndarray] = []
        self._pose: list[np.ndarray] = []
        self._on: list[bool] = []

    def sample(self) -> None:
        s = self.scene
        self._t.append(s.sim_time)
        self._holds.append(s.finger_box_contacts().all(axis=1))
        self._pose.append(s.box_pose())
        self._on.append(s.box_on_target_board())

    def record(self) -> EpisodeRecord:
        return EpisodeRecord(
            np.asarray(self._t), np.asarray(self._holds).reshape(-1, 2),
            np.asarray(self._pose).reshape(-1, 7), np.asarray(self._on, dtype=bool),
        )  # fmt: skip
