"""Acceptance: the scripted demonstrator through the harness, 50 evaluation trials."""

from __future__ import annotations

import json

import pytest

from worker.evaluation.evaluate import evaluate
from worker.evaluation.policies import policy_factory


@pytest.mark.slow
def test_scripted_baseline_50_trials(tmp_path):
    s = evaluate(policy_factory("scripted"), 50, 0, 2, tmp_path)
    d = s.to_dict()
    print(json.dumps({"counts": d["outcomes"]["counts"], "error_table": d["error_table"],
                      "timing": d["timing"], "artifacts": d["artifacts"]}))  # fmt: skip
    assert d["n_done"] == 50
    assert d["outcomes"]["binary_success"]["count"] >= 48  # >= 95 %
