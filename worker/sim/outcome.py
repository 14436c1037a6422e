"""Episode outcome: I full success, II single-gripper success, III box drop, IV full failure.

This module owns the outcome conditions (`tilt`, `resting_on_target`, `lifted`, `on_table`,
`fell_off`); both the final verdict and the rollout's early stop are built from them, so the
two can never disagree on what "placed" or "dropped" means.

`OutcomeMonitor` samples the scene during an episode (which fingers touch the box, the box pose,
whether the box touches the target board); `classify` turns that record into a verdict plus the
timestamps behind it, as a pure function so it can be tested on constructed records too.
`EarlyStop` watches the same conditions live and says when the verdict can no longer change.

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

from dataclasses import asdict, dataclass, field

import numpy as np

from control.vocab import ARM_NAMES, Outcome
from worker.sim import layout

REST_TOL = 0.01  # m: the box centre is "at" a resting height within this
FELL_OFF_Z = -0.05  # m: a box centre below the table top has left the table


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


# -- the conditions (box poses (..., 7): x y z qx qy qz qw in W) -------------------------------


def tilt(quat_xyzw: np.ndarray) -> np.ndarray:
    """Angle between the box z axis and W z, for (..., 4) quaternions."""
    x, y = quat_xyzw[..., 0], quat_xyzw[..., 1]
    cos_t = 1.0 - 2.0 * (x * x + y * y)
    return np.arccos(np.clip(cos_t, -1.0, 1.0))


def resting_on_target(
    box_pose: np.ndarray, on_target: np.ndarray, cfg: OutcomeConfig
) -> np.ndarray:
    """The box touches the target board, lies level, centred over it, at its resting height."""
    bx, by, _ = layout.SHELF_BOARD
    z_rest = layout.target_top() + layout.BOX_HALF_Z
    return (
        np.asarray(on_target, dtype=bool)
        & (tilt(box_pose[..., 3:]) < cfg.max_tilt)
        & (np.abs(box_pose[..., 0]) < bx / 2)
        & (np.abs(box_pose[..., 1] - layout.SHELF_Y) < by / 2 + cfg.board_margin)
        & (np.abs(box_pose[..., 2] - z_rest) < REST_TOL)
    )


def lifted(box_z: np.ndarray, held: np.ndarray, cfg: OutcomeConfig) -> np.ndarray:
    """Some gripper holds the box and its centre is `lift_height` above the table rest."""
    return (box_z > layout.BOX_HALF_Z + cfg.lift_height) & held


def on_table(box_z: np.ndarray) -> np.ndarray:
    """The box centre is within `REST_TOL` of (or below) its resting height on the table."""
    return box_z < layout.BOX_HALF_Z + REST_TOL


def fell_off(box_z: np.ndarray) -> np.ndarray:
    return box_z < FELL_OFF_Z


# -- the verdict over a whole episode -----------------------------------------------------------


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
    up = lifted(rec.box_pose[:, 2], holds.any(axis=1), cfg)
    if not up.any():
        return Verdict(Outcome.FULL_FAILURE, "box never lifted")
    i_lift = int(np.argmax(up))
    t_lift = float(t[i_lift])

    resting = resting_on_target(rec.box_pose, rec.on_target, cfg)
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
    who = [ARM_NAMES[a] for a in (0, 1) if lost[a] is not None]
    if not placed:
        why = f"lifted at {t_lift:.2f} s, not on the target shelf at the end"
        if who:
            why += "; contact lost by " + ", ".join(who)
        return Verdict(Outcome.BOX_DROP, why, t_lift, None, lost)
    if not who:
        return Verdict(Outcome.FULL_SUCCESS, "carried by both grippers and placed", t_lift,
                       t_placed, lost)  # fmt: skip
    return Verdict(Outcome.SINGLE_GRIPPER, f"placed, but {', '.join(who)} lost the box on the way",
                   t_lift, t_placed, lost)  # fmt: skip


# -- the same conditions, live -------------------------------------------------------------------


class EarlyStop:
    """Says when an episode's verdict is decided, fed one sample at a time.

    Decided: the box has rested on the target board with no gripper touching it for `settle_s`
    (placed and released: I or II can no longer change), or after a lift it has lain on the
    table untouched for `settle_s` (III: a drop), or it fell off the table. The verdict itself
    is always `classify` over the whole episode.
    """

    def __init__(self, settle_s: float, cfg: OutcomeConfig | None = None) -> None:
        self.settle_s = settle_s
        self.cfg = cfg or OutcomeConfig()
        self.lifted = False
        self._since: dict[str, float | None] = {"placed": None, "dropped": None}

    def update(
        self, t: float, holds: np.ndarray, box_pose: np.ndarray, on_target: bool
    ) -> str | None:
        """The stop reason once decided, else None; holds (2,) bool, box_pose (7,)."""
        z = float(box_pose[2])
        held = bool(np.any(holds))
        if lifted(z, held, self.cfg):
            self.lifted = True
        if fell_off(z):
            return "box fell off the table"
        state = {
            "placed": bool(resting_on_target(box_pose, on_target, self.cfg)) and not held,
            "dropped": self.lifted and not held and on_table(z),
        }
        for name, now in state.items():
            if not now:
                self._since[name] = None
            elif self._since[name] is None:
                self._since[name] = t
            elif t - self._since[name] >= self.settle_s - 1e-9:
                return {"placed": "placed and released", "dropped": "box dropped"}[name]
        return None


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
