"""calibrate_grasp: its params (validation, magnitudes, the CLI verb), the job through a real
worker, the real simulation and the DB, and the /calibration page showing its table."""

from __future__ import annotations

import httpx
import pytest
from pydantic import ValidationError

from control.job_kinds import CalibrateGraspParams
from control.world import WORLDS


def test_params_magnitudes_and_world():
    p = CalibrateGraspParams(max_offset_cm=4, n_magnitudes=5, families="twist, stretch,twist")
    assert p.families == "twist,stretch"  # normalised, duplicates dropped
    assert p.magnitudes() == [(0.0, 0.0), (0.01, 2.0), (0.02, 4.0), (0.03, 6.0), (0.04, 8.0)]
    assert p.resolved_world() == WORLDS["tight-9N"]
    q = CalibrateGraspParams(world="compliant-9N", world_set={"gripper.mount_stiffness": 400})
    assert q.resolved_world().gripper.mount_stiffness == 400


@pytest.mark.parametrize(
    ("params", "field"),
    [({"families": "bend"}, "families"), ({"modes": ""}, "modes"),
     ({"n_magnitudes": 1}, "n_magnitudes"), ({"world_set": {"gripper.mount_stiffness": 0}},
                                             "world_set")],
)  # fmt: skip
def test_bad_params_name_the_field(params, field):
    with pytest.raises(ValidationError) as err:
        CalibrateGraspParams(**params)
    assert field in str(err.value)


def test_bad_calibration_job_is_422_naming_the_field(live_app):
    body = {"kind": "calibrate_grasp", "params": {"families": "stretch,bend"}}
    r = httpx.post(f"{live_app.url}/api/jobs", json=body)
    assert r.status_code == 422, r.text
    assert any("families" in d["loc"] for d in r.json()["detail"])


def test_cli_verb_builds_the_params():
    import argparse

    from worker.cli_jobs import add_params_options, params_from_args

    ap = argparse.ArgumentParser()
    add_params_options(ap, CalibrateGraspParams)
    args = ap.parse_args(["--world", "firm-16N", "--seeds", "3", "--modes", "abrupt,drift"])
    p = CalibrateGraspParams(**params_from_args(args, CalibrateGraspParams))
    assert (p.world, p.n_seeds, p.modes) == ("firm-16N", 3, "abrupt,drift")
    assert CalibrateGraspParams.cli_verb == ("calibrate",)


def test_calibration_job_runs_and_its_page_shows_it(settings, queue, workers, live_app):
    params = {"world": "firm-16N", "n_seeds": 1, "n_magnitudes": 2, "max_offset_cm": 1.0}
    job = queue.enqueue("calibrate_grasp", params)
    assert workers.start("--exit-when-idle").wait(timeout=400) == 0
    final = queue.get(job.id)
    assert final.state == "succeeded", final.error
    cells = final.result["cells"]
    assert [(c["d"], c["theta_deg"], c["n"]) for c in cells] == [(0.0, 0.0, 1), (0.01, 2.0, 1)]
    assert all(c["failures"] == 0 for c in cells)  # 16 N holds a 1 cm / 2 deg offset
    assert final.result["seeds"] == [2000] and final.result["label"].startswith("firm-16N")
    page = httpx.get(f"{live_app.url}/calibration")
    assert page.status_code == 200
    assert f'data-job="{job.id}"' in page.text and "0/1" in page.text
    assert "data-curves=" in page.text and "stretch/abrupt" in page.text


def test_curves_start_at_the_clean_carry_once():
    from app.routes.calibration import curves

    def cell(family, mode, d, fail):
        return {"family": family, "mode": mode, "d": d, "theta_deg": 200 * d, "fail_rate": fail,
                "fail_low": 0.0, "fail_high": 1.0, "f_int_mean": 10 * d}  # fmt: skip

    cells = [cell("stretch", "abrupt", 0.0, 0.0), cell("stretch", "abrupt", 0.02, 0.5),
             cell("twist", "drift", 0.02, 0.1), cell("stretch", "abrupt", 0.01, 0.2)]  # fmt: skip
    got = curves(7, {"label": "w", "cells": cells})
    assert [c["name"] for c in got] == ["job 7 · w · stretch/abrupt", "job 7 · w · twist/drift"]
    assert got[0]["x"] == [0.0, 1.0, 2.0] and got[0]["fail"] == [0.0, 0.2, 0.5]
    assert got[1]["x"] == [0.0, 2.0] and got[1]["theta"] == [0.0, 4.0]
