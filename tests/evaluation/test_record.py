"""Trial artifacts: round trip, commit point, no pickles."""

from __future__ import annotations

import json

import numpy as np
import pytest

from worker.evaluation.record import load_meta, load_trial, save_trial, trial_paths
from worker.evaluation.rollout import TrialRecord


def _record(index: int = 3) -> TrialRecord:
    rng = np.random.default_rng(0)
    arrays = {
        "t": np.arange(5) / 10,
        "joints": rng.normal(size=(5, 14)),
        "holds": np.array([[True, False]] * 5),
        "chunks": rng.normal(size=(2, 16, 16)).astype(np.float32),
        "chunk_pos_cm": np.array([[np.nan] * 16, list(range(16))], dtype=np.float64),
        "chunk_rot_deg": np.zeros((2, 16)),
    }
    meta = {"index": index, "outcome": "IV", "verdict": {"t_lift": None}}
    return TrialRecord(meta, arrays)


def test_round_trip_and_commit(tmp_path):
    rec = _record()
    meta = save_trial(tmp_path, rec)
    assert meta["bytes"] > 0 and meta["artifact"] == "trial_00003.npz"
    back = load_trial(tmp_path, 3)
    np.testing.assert_array_equal(back.arrays["joints"], rec.arrays["joints"])
    np.testing.assert_array_equal(back.arrays["holds"], rec.arrays["holds"])
    assert back.arrays["chunk_pos_cm"].dtype == np.float32  # stored compactly
    np.testing.assert_array_equal(
        np.isnan(back.arrays["chunk_pos_cm"]), np.isnan(rec.arrays["chunk_pos_cm"])
    )
    assert back.meta["outcome"] == "IV" and back.meta["verdict"]["t_lift"] is None
    leftovers = [p.name for p in (tmp_path / "trials").iterdir() if "tmp" in p.name]
    assert leftovers == []


def test_npz_without_json_is_not_complete(tmp_path):
    save_trial(tmp_path, _record(1))
    npz, js = trial_paths(tmp_path, 1)
    js.unlink()
    assert load_meta(tmp_path, 1) is None
    with pytest.raises(FileNotFoundError):
        load_trial(tmp_path, 1)


def test_object_arrays_refused(tmp_path):
    rec = _record()
    rec.arrays["bad"] = np.array([{"a": 1}], dtype=object)
    with pytest.raises(TypeError):
        save_trial(tmp_path, rec)
    assert load_meta(tmp_path, 3) is None


def test_meta_is_strict_json(tmp_path):
    rec = _record()
    rec.meta["x"] = float("nan")
    with pytest.raises(ValueError):
        save_trial(tmp_path, rec)
    _, js = trial_paths(tmp_path, 3)
    assert not js.exists()
    save_trial(tmp_path, _record())
    assert json.loads(js.read_text())["index"] == 3
