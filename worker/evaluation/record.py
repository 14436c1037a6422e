"""Per-trial artifact: `trials/trial_NNNNN.npz` (arrays) + `trial_NNNNN.json` (meta).

Both are written to a temporary name and renamed; the JSON is written last and is the commit
point, so a trial is complete exactly when its JSON exists (a killed process leaves at most
a stray npz that the re-run overwrites). Loaded with allow_pickle=False: no object arrays.

Arrays (N policy steps, C chunks, H horizon; times in s of simulated time):
  t (N+1,) f8              knot times k / 10 Hz (t[0] = 0, the reset)
  joints (N+1, 14) f8      measured joints at t_k (the executed joint trajectory)
  command (N+1, 16) f8     command in force at t_k: the knot the first-order hold reached
                           ([q_left, q_right, grip_left, grip_right], INTERFACES.md)
  holds (N+1, 2) bool      both fingers of the left / right gripper touch the box
  opening (N+1, 2) f4      finger opening (m, 2 x finger joint) of each gripper
  box_pose (N+1, 7) f4     x y z qx qy qz qw of the box centre
  chunk_t (C,) f8          observation time of each prediction
  chunks (C, H, 16) f4     every predicted chunk, row i for chunk_t - (To-1)/10 + i/10
  chunk_held (C,) bool     prediction made while both grippers held the box (HoldRule)
  chunk_pos_cm, chunk_rot_deg (C, H) f4   knot constraint errors (NaN when not held)
  chunk_infer_s (C,) f4    wall time of each prediction
  knot_held (N+1,) bool    both grippers hold the box at t_k (HoldRule; the OBS_HELD mark)
  cmd_pos_cm, cmd_rot_deg (N+1,) f4   executed-command constraint error: the largest over the
                           physics-rate commands of the segment ending at t_k, against the
                           X_LR_ref of the chunk that commanded it (NaN outside held knots)
  internal_force (N+1, 6) f4   internal force of that segment's physics steps
                           (internal_force.COLUMNS: mean/max |f_int|, max tension, max
                           squeeze, mean/max |tau_int|; N, N m; NaN where the grippers did not
                           carry the box alone)
  grip_wrench (N+1, 2, 6) f4   each arm's contact wrench on the box after t_k's last step
                           ([f, tau] in W, torque about the box centre)
  pad_normal (N+1, 2, 2) f4    each finger's normal force on the box then (N)
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from worker.data.artifacts import write_atomic
from worker.evaluation.rollout import TrialRecord

STORED_DTYPES = {
    "chunk_pos_cm": np.float32, "chunk_rot_deg": np.float32,
    "cmd_pos_cm": np.float32, "cmd_rot_deg": np.float32,
}  # fmt: skip


def trial_stem(index: int) -> str:
    return f"trial_{index:05d}"


def trial_paths(out_dir: Path, index: int) -> tuple[Path, Path]:
    d = Path(out_dir) / "trials"
    return d / f"{trial_stem(index)}.npz", d / f"{trial_stem(index)}.json"


def save_trial(out_dir: Path, record: TrialRecord) -> dict:
    """Write the trial's npz then its JSON; returns the meta with `artifact` and `bytes`."""
    npz_path, json_path = trial_paths(out_dir, record.meta["index"])
    buf = io.BytesIO()
    arrays = {k: np.asarray(v, dtype=STORED_DTYPES.get(k)) for k, v in record.arrays.items()}
    if any(v.dtype == object for v in arrays.values()):
        raise TypeError("object arrays cannot be stored (loaded with allow_pickle=False)")
    np.savez_compressed(buf, **arrays)
    payload = buf.getvalue()
    write_atomic(npz_path, payload)
    meta = {**record.meta, "artifact": npz_path.name, "bytes": len(payload)}
    text = json.dumps(meta, separators=(",", ":"), allow_nan=False)
    write_atomic(json_path, text.encode())
    meta["bytes"] += len(text)
    return meta


def load_meta(out_dir: Path, index: int) -> dict | None:
    """The committed meta of trial `index`, or None if it is not complete."""
    npz_path, json_path = trial_paths(out_dir, index)
    if not json_path.exists() or not npz_path.exists():
        return None
    return json.loads(json_path.read_text())


def load_trial(out_dir: Path, index: int) -> TrialRecord:
    meta = load_meta(out_dir, index)
    if meta is None:
        raise FileNotFoundError(f"trial {index} has no complete record in {out_dir}")
    npz_path, _ = trial_paths(out_dir, index)
    with np.load(npz_path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    return TrialRecord(meta, arrays)
