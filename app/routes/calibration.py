"""The grasp calibration page: the table and dose-response curves of `calibrate_grasp` jobs.

The numbers are the job's result (worker/evaluation/calibration.py); this route only selects
the finished jobs and groups their cells into curves, one per world x family x mode, so the
browser plots what it is given.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Query, Request
from fastapi.responses import HTMLResponse
from sqlalchemy import select

from app.deps import SessionDep
from app.routes.pages import render
from control.job_kinds import CalibrateGraspParams
from control.models import Job, JobState

router = APIRouter(include_in_schema=False)
KIND = CalibrateGraspParams.kind


def curves(job_id: int, result: dict[str, Any]) -> list[dict[str, Any]]:
    """One curve per (family, mode) of a result: offset (cm), failure rate with its Wilson
    interval, mean internal force; the clean carry (offset 0) starts every curve."""
    cells = result.get("cells", [])
    clean = [c for c in cells if c["d"] == 0.0 and c["theta_deg"] == 0.0]
    keys = dict.fromkeys((c["family"], c["mode"]) for c in cells if c not in clean)
    out = []
    for family, mode in keys or [("stretch", "abrupt")]:
        own = [c for c in cells if (c["family"], c["mode"]) == (family, mode) and c not in clean]
        pts = clean + own
        pts = sorted(pts, key=lambda c: (c["d"], c["theta_deg"]))
        out.append({
            "name": f"job {job_id} · {result.get('label', '?')} · {family}/{mode}",
            "x": [round(100 * c["d"], 3) for c in pts],
            "theta": [c["theta_deg"] for c in pts],
            "fail": [c["fail_rate"] for c in pts],
            "low": [c["fail_low"] for c in pts],
            "high": [c["fail_high"] for c in pts],
            "force": [c["f_int_mean"] for c in pts],
        })  # fmt: skip
    return out


@router.get("/calibration", response_class=HTMLResponse)
def calibration_page(
    request: Request, session: SessionDep, limit: int = Query(default=12, ge=1, le=100)
) -> HTMLResponse:
    jobs = session.scalars(
        select(Job)
        .where(Job.kind == KIND, Job.state == JobState.succeeded.value)
        .order_by(Job.id.desc())
        .limit(limit)
    ).all()
    runs = [(j.id, j.result or {}) for j in jobs]
    plot = [c for job_id, r in runs for c in curves(job_id, r)]
    return render(request, "calibration.html", runs=runs, curves=plot, page="calibration")
