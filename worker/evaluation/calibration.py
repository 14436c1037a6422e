"""Grasp calibration: how often a carry fails, and how hard the grippers fight over the box,
as a function of a relative-pose error introduced mid-air (issue 14, docs/WORLD.md).

Each carry is the scripted demonstrator (seeded, like the study's evaluation) with the pick-
and-place stream edited once the box is lifted: the transform lock is released and the right
gripper's target is moved off the grasp by an offset in its own tool frame G (x toward the box
centre, y across the box, z down):

    stretch  -d along x, theta about z     squeeze  +d along x, theta about z
    sideways  d along y, theta about z     twist    theta about x (the box axis)

either abruptly (minimum-jerk over `ABRUPT_S`, the plan offset's 0.5 s) or as a slow drift
(linear over the carry and insertion); it is kept to the end. A physics-step hook measures
the internal force (`worker/evaluation/internal_force.py`) while the grippers alone carry the
box after the offset began. Failure is the outcome not being I or II; rates carry Wilson
intervals (`worker/evaluation/stats.py`). Lives here, not in demos, because it needs the
internal-force decomposition of this layer.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from control.vocab import SUCCESS_OUTCOMES
from control.world import WorldConfig
from worker.demos.expert import Demonstrator, ExpertConfig
from worker.episode.stream import TeleopStream
from worker.evaluation.internal_force import carried, internal_wrench
from worker.evaluation.stats import wilson_interval
from worker.sim.contact_forces import gripper_box_contact
from worker.sim.env import BimanualBoxEnv, StepHook
from worker.sim.world import env_config

FAMILIES = ("stretch", "squeeze", "sideways", "twist")
MODES = ("abrupt", "drift")
ABRUPT_S = 0.5  # s, like the plan offset (worker/demos/plan.py)
DRIFT_PHASES = ("carry", "insert")  # a drift ramps over these phases
MAGNITUDES = ((0.0, 0.0), (0.01, 2.0), (0.02, 4.0), (0.03, 6.0), (0.04, 8.0))  # (m, deg)


def offset_G(family: str, d: float, theta: float) -> np.ndarray:
    """X_GG' (4, 4): the right gripper's offset in its own tool frame (d m, theta rad)."""
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")
    t = {"stretch": (-d, 0, 0), "squeeze": (d, 0, 0), "sideways": (0, d, 0), "twist": (0, 0, 0)}
    axis = (1.0, 0.0, 0.0) if family == "twist" else (0.0, 0.0, 1.0)
    X = np.eye(4)
    X[:3, :3] = Rotation.from_rotvec(theta * np.asarray(axis)).as_matrix()
    X[:3, 3] = t[family]
    return X


def offset_edit(
    family: str, mode: str, d: float, theta: float, marks: dict | None = None
) -> Callable[[TeleopStream], TeleopStream]:
    """A `Demonstrator.run(edit=...)` that offsets the right gripper from the end of the lift
    on (unlocked, so each arm follows its own target); `marks` receives the offset's start
    time `t_offset` (s, the stream's clock)."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")

    def edit(s: TeleopStream) -> TeleopStream:
        lift = np.flatnonzero(s.phase == "lift")
        if lift.size == 0 or (d == 0.0 and theta == 0.0):
            return s
        k0 = int(lift[-1]) + 1
        t0 = float(s.t[k0 - 1])
        if mode == "abrupt":
            t1 = t0 + ABRUPT_S
        else:
            ramp = np.flatnonzero(np.isin(s.phase, DRIFT_PHASES))
            t1 = float(s.t[ramp[-1]]) if ramp.size else t0 + ABRUPT_S
        X = s.X_WG.copy()
        lock = s.lock.copy()
        for k in range(k0, len(s)):
            r = min(1.0, (float(s.t[k]) - t0) / (t1 - t0))
            if mode == "abrupt":
                r = r * r * r * (10.0 - 15.0 * r + 6.0 * r * r)  # minimum jerk
            X[k, 1] = X[k, 1] @ offset_G(family, r * d, r * theta)
            lock[k] = False
        if marks is not None:
            marks["t_offset"] = t0
        return TeleopStream(s.t, X, s.psi, lock, s.control_arm, s.grip, s.phase)

    return edit


class CarryForceHook(StepHook):
    """Internal force at every physics step while the grippers alone carry the box, from
    `t_from` (s, env clock) on: |f_int|, tension (+ stretch), |tau_int|, pad normal sum, and
    the compliant mounts' mean spring force k x (0 with rigid mounts: an independent reading
    of the tension, from joint states instead of contacts)."""

    def __init__(self, env: BimanualBoxEnv) -> None:
        self.env = env
        self.k_mount = env.config.scene.gripper.mount_stiffness or 0.0
        self.t_from = math.inf
        self.rows: list[tuple[float, float, float, float, float]] = []

    def target(self, q14: np.ndarray, alpha: float) -> np.ndarray:
        return q14

    def stepped(self) -> None:
        if self.env.time < self.t_from:
            return
        g = gripper_box_contact(self.env.scene)
        if not carried(g):
            return
        w = internal_wrench(g.wrench, g.centroid, g.p_WO)
        self.rows.append(
            (
                float(np.linalg.norm(w["f_int"])),
                float(w["tension"]),
                float(np.linalg.norm(w["tau_int"])),
                float(g.pad_normal.sum()),
                self.k_mount * float(self.env.scene.mount_deflection().mean()),
            )
        )

    def summary(self) -> dict:
        """Means and peaks over the measured steps (None where the box was never carried)."""
        a = np.asarray(self.rows, dtype=np.float64).reshape(-1, 5)
        if not len(a):
            return {"n_steps": 0, "f_mean": None, "f_max": None, "tension_mean": None,
                    "tension_max": None, "tau_mean": None, "pad_normal_mean": None,
                    "mount_force_mean": None}  # fmt: skip
        return {
            "n_steps": int(len(a)),
            "f_mean": float(a[:, 0].mean()),
            "f_max": float(a[:, 0].max()),
            "tension_mean": float(a[:, 1].mean()),
            "tension_max": float(np.abs(a[:, 1]).max()),
            "tau_mean": float(a[:, 2].mean()),
            "pad_normal_mean": float(a[:, 3].mean()),
            "mount_force_mean": float(a[:, 4].mean()),
        }


class MeteredEnv(BimanualBoxEnv):
    """The environment with a `CarryForceHook` on every physics step of every command."""

    def __init__(self, world: WorldConfig) -> None:
        super().__init__(env_config(world, images=False))
        self.meter = CarryForceHook(self)

    def apply(self, action: np.ndarray, duration: float | None = None, hook=None) -> None:
        super().apply(action, duration, self.meter if hook is None else hook)


@dataclass(frozen=True)
class Cell:
    """One grid cell: an offset family and mode at a magnitude (d m, theta deg)."""

    family: str
    mode: str
    d: float
    theta_deg: float


def carry(env: MeteredEnv, demo: Demonstrator, seed: int, cell: Cell, distribution: str) -> dict:
    """One seeded carry with the cell's offset: outcome and internal force after the offset."""
    marks: dict = {}
    edit = offset_edit(cell.family, cell.mode, cell.d, math.radians(cell.theta_deg), marks)
    env.meter.rows = []
    env.meter.t_from = math.inf

    def edit_and_arm(s: TeleopStream) -> TeleopStream:
        out = edit(s)
        lift = np.flatnonzero(s.phase == "lift")
        # the meter starts at the offset (or, clean, where it would start)
        env.meter.t_from = marks.get("t_offset", float(s.t[lift[-1]]) if lift.size else 0.0)
        return out

    ep = demo.run(seed, distribution, edit=edit_and_arm)
    o = ep.attrs["outcome"]
    return {"seed": int(seed), "outcome": o["outcome"], "reason": o["reason"],
            **env.meter.summary()}  # fmt: skip


def _mean(xs: Sequence[float | None]) -> float | None:
    v = [x for x in xs if x is not None]
    return float(np.mean(v)) if v else None


def summarize_cell(cell: Cell, trials: Sequence[dict]) -> dict:
    """Failure rate with its Wilson interval, outcome counts, and trial-mean internal force."""
    n = len(trials)
    fails = sum(t["outcome"] not in SUCCESS_OUTCOMES for t in trials)
    w = wilson_interval(fails, n)
    counts = {k: sum(t["outcome"] == k for t in trials) for k in ("I", "II", "III", "IV")}
    return {
        "family": cell.family, "mode": cell.mode, "d": cell.d, "theta_deg": cell.theta_deg,
        "n": n, "failures": fails, "fail_rate": w.p_hat, "fail_low": w.low,
        "fail_high": w.high, "outcomes": counts,
        "f_int_mean": _mean([t["f_mean"] for t in trials]),
        "f_int_max": _mean([t["f_max"] for t in trials]),
        "tension_mean": _mean([t["tension_mean"] for t in trials]),
        "tension_max": _mean([t["tension_max"] for t in trials]),
        "tau_int_mean": _mean([t["tau_mean"] for t in trials]),
        "pad_normal_mean": _mean([t["pad_normal_mean"] for t in trials]),
    }  # fmt: skip


def calibrate(
    world: WorldConfig,
    seeds: Sequence[int],
    cells: Sequence[Cell],
    distribution: str = "eval",
    progress: Callable[[float, str], None] | None = None,
) -> dict:
    """Every cell x seed carry in `world` (one process, one env): per-cell summaries (in the
    order of `cells`) and the trials themselves."""
    env = MeteredEnv(world)
    demo = Demonstrator(env, ExpertConfig(policy_hz=world.rates.policy_hz, images=False))
    rows, trials = [], []
    total, done = len(cells) * len(seeds), 0
    try:
        for cell in cells:
            got = []
            for s in seeds:
                got.append(carry(env, demo, s, cell, distribution))
                done += 1
                if progress is not None:
                    progress(done / total, f"{cell.family}/{cell.mode} {cell.d:g} m: seed {s}")
            rows.append(summarize_cell(cell, got))
            trials.extend({**t, "family": cell.family, "mode": cell.mode, "d": cell.d,
                           "theta_deg": cell.theta_deg} for t in got)  # fmt: skip
    finally:
        env.close()
    return {"world": world.model_dump(mode="json"), "label": world.label(),
            "distribution": distribution, "seeds": list(map(int, seeds)), "cells": rows,
            "trials": trials}  # fmt: skip


def grid(
    families: Sequence[str], modes: Sequence[str], magnitudes: Sequence[tuple[float, float]]
) -> list[Cell]:
    """Cells of a grid; the zero magnitude (a clean carry) appears once, as stretch/abrupt."""
    cells: list[Cell] = []
    for d, th in magnitudes:
        if d == 0.0 and th == 0.0:
            cells.append(Cell("stretch", "abrupt", 0.0, 0.0))
            continue
        cells.extend(Cell(f, m, float(d), float(th)) for f in families for m in modes)
    return cells
