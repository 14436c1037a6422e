"""A study's state and report, read from the rows its jobs wrote: per cell (and per execution
option when the study has an `execution` axis: one row per cell x execution) the dataset,
policy and run, the outcome counts with Wilson intervals, the knot and executed-command
errors, the internal force and the curvature statistics; per level the study's Table I;
across cells the pooled correlation summary and a binomial GLM of success on log(size) and
eta (per execution option). The app serves it as JSON, CSV and one self-contained HTML
file."""

from __future__ import annotations

import csv
import io
import math
from typing import Any

import numpy as np
from pydantic import BaseModel, Field
from sqlalchemy.orm import Session

from control.comparison import hand_label_mark, summarize_across_policies
from control.glm import fit_binomial
from control.models import Dataset, EvalRun, Job, JobState, Study
from control.results import DatasetStats, RunSummary
from control.studies import StudyDefinition, cell_name, job_ids
from control.vocab import OUTCOMES

STAGES = ("train", "evaluate", "analyze")


class CellStatus(BaseModel):
    size: int
    level: str
    eta: float
    train_seed: int
    execution: str = "plain"  # the execution option's label (docs/specs/execution.md)
    key: str = ""  # "size/level/s<seed>" (+ "/<execution>" with an execution axis)
    state: str  # waiting | running | succeeded | failed | blocked | short | cancelled
    stages: dict[str, str | None] = Field(default_factory=dict)  # stage -> job state
    job_ids: dict[str, int | None] = Field(default_factory=dict)
    progress: float = 0.0
    dataset_id: int | None = None
    policy_id: int | None = None
    run_id: int | None = None
    reason: str | None = None


class StudyStatus(BaseModel):
    id: int
    name: str
    state: str
    definition: dict[str, Any]
    cells: list[CellStatus]
    setup: dict[str, str | None]  # source, level/*, subsets -> job state
    levels: dict[str, int | None]  # level name -> perturbed dataset id
    source_dataset_id: int | None = None
    jobs: dict[str, int]  # state -> count


def _state(job: Job | None) -> str | None:
    return None if job is None else job.state


def _cell_state(stages: dict[str, Job | None]) -> tuple[str, str | None]:
    jobs = [j for j in stages.values() if j is not None]
    if not jobs:
        return "waiting", None
    for j in jobs:
        if j.state == JobState.blocked.value:
            short = "short" in (j.message or "")
            return ("short" if short else "blocked"), (j.message or "").removeprefix("blocked: ")
        if j.state in (JobState.failed.value, JobState.cancelled.value):
            lines = (j.error or j.message or "").strip().splitlines()
            return j.state, lines[-1] if lines else None
    if all(j.state == JobState.succeeded.value for j in jobs):
        return "succeeded", None
    if any(j.state == JobState.running.value for j in jobs):
        return "running", None
    return "waiting", None


def study_status(s: Session, study: Study) -> StudyStatus:
    defn = StudyDefinition.stored(study.config)
    found = job_ids(s, defn)
    subsets = found.get("subsets")
    cells_ds = ((subsets.result or {}).get("cells") or {}) if subsets is not None else {}
    cells = []
    grid = [(size, lv, seed, *ex) for size in defn.sizes for lv in defn.levels
            for seed in defn.train.seeds for ex in defn.executions()]  # fmt: skip
    for size, lv, seed, suffix, ex in grid:
        tag = f"{size}/{lv.name}/s{seed}"
        names = {"train": f"train/{tag}", "evaluate": f"evaluate/{tag}{suffix}",
                 "analyze": f"analyze/{tag}{suffix}"}  # fmt: skip
        stages = {st: found.get(n) for st, n in names.items() if n in found}
        state, reason = _cell_state(stages)
        train, ev = stages.get("train"), stages.get("evaluate")
        done = sum(
            1.0 if j.state == JobState.succeeded.value else float(j.progress or 0)
            for j in stages.values() if j is not None
        )  # fmt: skip
        cells.append(CellStatus(
            size=size, level=lv.name, eta=lv.eta, train_seed=seed, execution=ex.label,
            key=f"{tag}{suffix}", state=state,
            stages={k: _state(v) for k, v in stages.items()},
            job_ids={k: (v.id if v else None) for k, v in stages.items()},
            progress=done / max(1, len(stages)),
            dataset_id=cells_ds.get(cell_name(size, lv.name)),
            policy_id=(train.result or {}).get("policy_id") if train else None,
            run_id=(ev.result or {}).get("run_id") if ev else None,
            reason=reason,
        ))  # fmt: skip
    setup_names = ["source"] * ("source" in found) + [f"level/{lv.name}" for lv in defn.levels]
    setup = {n: _state(found.get(n)) for n in [*setup_names, "subsets"]}
    levels = {
        lv.name: ((found[f"level/{lv.name}"].result or {}).get("dataset_id")
                  if found.get(f"level/{lv.name}") else None)
        for lv in defn.levels
    }  # fmt: skip
    counts: dict[str, int] = {}
    for j in found.values():
        if j is not None:
            counts[j.state] = counts.get(j.state, 0) + 1
    all_states = [c.state for c in cells] + [v or "waiting" for v in setup.values()]
    alive = counts.get(JobState.queued.value, 0) + counts.get(JobState.running.value, 0)
    if all(x in ("succeeded", "short") for x in all_states):
        state = "succeeded"
    elif study.cancel_requested:
        state = "cancelled"
    elif not alive:
        state = "failed"  # nothing left to run and not everything succeeded
    elif counts.get(JobState.running.value) or counts.get(JobState.succeeded.value):
        state = "running"
    else:
        state = "queued"
    src_job = found.get("source")
    source_id = (
        (src_job.result or {}).get("dataset_id") if src_job is not None
        else getattr(defn.source, "dataset_id", None)
    )  # fmt: skip
    return StudyStatus(id=study.id, name=study.name, state=state, definition=study.config,
                       cells=cells, setup=setup, levels=levels, jobs=counts,
                       source_dataset_id=source_id)  # fmt: skip


# -- report ----------------------------------------------------------------------------------


def _interval(w: Any) -> dict[str, float | None]:
    if w is None:
        return {"low": None, "high": None}
    return {"low": w.low, "high": w.high}


def _corr(analysis: dict | None) -> dict[str, Any]:
    """Pearson / Spearman of knot error vs K with their rollout-bootstrap intervals, and the
    JS divergence (nats) of mean / max rollout curvature across outcomes with p-values."""
    if not analysis:
        return {}
    out: dict[str, Any] = {}
    for err in ("pos_err", "rot_err"):
        block = (analysis.get("correlation") or {}).get(err) or {}
        for coef in ("pearson", "spearman"):
            boot = (block.get("bootstrap") or {}).get(coef) or {}
            out[f"{err}.{coef}"] = {
                "statistic": (block.get(coef) or {}).get("statistic"),
                "low": boot.get("low"), "high": boot.get("high"),
            }  # fmt: skip
    for stat in ("K_mean", "K_max"):
        d = (analysis.get("divergence") or {}).get(stat) or {}
        out[f"js.{stat}"] = {"js": d.get("js"), "pvalue": d.get("pvalue")}
    return out


def force_row(sm: RunSummary) -> dict[str, Any]:
    """The internal force of a run as the report and the comparison show it (N): the time
    mean of |f_int| pooled over held knots, and the per-trial peaks of |f_int| (median, max)
    and of the tension; `filter` says how the stored figures were sampled (internal_force.md)."""
    f = sm.force or {}
    peaks = (f.get("per_trial") or {}).get("f_max") or {}
    tension = (f.get("per_trial") or {}).get("tension_max") or {}
    return {
        "n_trials": f.get("n_trials", 0), "n_knots": f.get("n_knots", 0),
        "mean": f.get("f_mean"), "peak_median": peaks.get("q50"), "peak_max": f.get("f_max"),
        "tension_peak_median": tension.get("q50"), "filter": f.get("filter"),
    }  # fmt: skip


def cell_report(cell: CellStatus, run: EvalRun | None) -> dict[str, Any]:
    row: dict[str, Any] = {
        "size": cell.size, "level": cell.level, "eta": cell.eta, "train_seed": cell.train_seed,
        "execution": cell.execution, "key": cell.key,
        "state": cell.state, "reason": cell.reason, "dataset_id": cell.dataset_id,
        "policy_id": cell.policy_id, "run_id": cell.run_id,
    }  # fmt: skip
    if run is None or not run.summary:
        return row
    sm = RunSummary.model_validate(run.summary)
    pos, rot = sm.errors.pos_cm, sm.errors.rot_deg
    row.update(
        n_trials=sm.n,
        outcomes={o: int(sm.counts.get(o, 0)) for o in OUTCOMES},
        binary_success_rate=sm.binary_success_rate,
        binary_success_wilson=_interval(sm.wilson_binary_success),
        full_success_rate=sm.full_success_rate,
        full_success_wilson=_interval(sm.wilson_full_success),
        knot_pos_cm={"mean": pos.mean, "std": pos.std, "median": pos.q50, "n": pos.n},
        knot_rot_deg={"mean": rot.mean, "std": rot.std, "median": rot.q50, "n": rot.n},
        command_pos_cm={k: (sm.command_errors.get("position_cm") or {}).get(k)
                        for k in ("mean", "max", "n")},
        execution_options=sm.execution,
        force=force_row(sm),
        curvature=_corr((run.summary or {}).get("analysis")),
    )  # fmt: skip
    mark = hand_label_mark(run.params, run.summary, run.n_trials)
    if mark is not None:  # a hardware run: its success is over the labelled trials only
        row["hand_labelled"] = mark
    return row


def _glm(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Binary success on log(size) and eta over the finished cells; the seed's two claims are
    'success rises with data' (log_size > 0) and 'falls with perturbation' (eta < 0)."""
    done = [r for r in rows if r.get("n_trials")]
    if len(done) < 3:
        return {"status": "too few cells", "n_cells": len(done)}
    X = np.array([[1.0, math.log(r["size"]), r["eta"]] for r in done])
    y = np.array([r["outcomes"]["I"] + r["outcomes"]["II"] for r in done], dtype=float)
    m = np.array([r["n_trials"] for r in done], dtype=float)
    try:
        fit = fit_binomial(X, y, m, ["intercept", "log_size", "eta"])
    except (ValueError, np.linalg.LinAlgError) as err:
        return {"status": str(err), "n_cells": len(done)}
    coefs = {c.name: c.__dict__ for c in fit.coefficients}

    def claim(name: str, sign: int) -> str:
        c = fit.coef(name)
        if (c.low > 0 and sign > 0) or (c.high < 0 and sign < 0):
            return "supported"
        if (c.high < 0 and sign > 0) or (c.low > 0 and sign < 0):
            return "contradicted"
        return "not resolved (interval spans 0)"

    return {
        "status": "ok", "n_cells": len(done), "deviance": fit.deviance,
        "converged": fit.converged, "coefficients": coefs,
        "claims": {"success rises with data": claim("log_size", +1),
                   "success falls with perturbation": claim("eta", -1)},
    }  # fmt: skip


def _by_execution(rows: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        out.setdefault(r["execution"], []).append(r)
    return out


def study_report(s: Session, study: Study) -> dict[str, Any]:
    status = study_status(s, study)
    rows = [cell_report(c, s.get(EvalRun, c.run_id) if c.run_id else None) for c in status.cells]
    table1 = {}
    for level, ds_id in status.levels.items():
        ds = s.get(Dataset, ds_id) if ds_id else None
        st = DatasetStats.model_validate(ds.stats) if ds is not None and ds.stats else None
        table1[level] = None if st is None else {
            "episodes": st.episodes,
            "pos_err_cm": st.transport_pos_err_cm_mean,
            "pos_err_cm_std": st.transport_pos_err_cm_std,
            "rot_err_deg": st.transport_rot_err_deg_mean,
            "rot_err_deg_std": st.transport_rot_err_deg_std,
            "measured_pos_err_cm": st.measured_transport_pos_err_cm_mean,
            "measured_rot_err_deg": st.measured_transport_rot_err_deg_mean,
        }  # fmt: skip
    analyses: dict[str, list[dict]] = {}
    for c in status.cells:
        run = s.get(EvalRun, c.run_id) if c.run_id else None
        if run is not None and (run.summary or {}).get("analysis"):
            analyses.setdefault(c.execution, []).append(run.summary["analysis"])
    by_ex = _by_execution(rows)
    pooled = {ex: summarize_across_policies(analyses[ex]) if analyses.get(ex) else
              {"n_policies": 0} for ex in by_ex}  # fmt: skip
    glms = {ex: _glm(r) for ex, r in by_ex.items()}
    first = next(iter(by_ex))  # the first execution option (plain without the axis)
    return {
        "study": {"id": study.id, "name": study.name, "state": status.state},
        "definition": study.config,
        "executions": list(by_ex),
        "cells": rows,
        "table1": table1,
        "pooled_correlation": pooled[first],
        "glm": glms[first],
        "pooled_correlation_by_execution": pooled,
        "glm_by_execution": glms,
    }


CSV_COLUMNS = (
    "size", "level", "eta", "train_seed", "execution", "state", "dataset_id", "policy_id", "run_id",
    "n_trials", "I", "II", "III", "IV", "binary_success_rate", "binary_low", "binary_high",
    "full_success_rate", "full_low", "full_high", "pos_cm_mean", "pos_cm_std", "rot_deg_mean",
    "rot_deg_std", "cmd_pos_cm_mean", "force_mean_n", "force_peak_median_n", "force_peak_max_n",
    "pearson_pos", "spearman_pos", "js_K_mean", "js_K_max", "reason",
)  # fmt: skip


def report_csv(report: dict[str, Any]) -> str:
    """One row per cell (per cell x execution option with an execution axis)."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(CSV_COLUMNS)
    for r in report["cells"]:
        oc = r.get("outcomes") or {}
        bw, fw = r.get("binary_success_wilson") or {}, r.get("full_success_wilson") or {}
        pos, rot = r.get("knot_pos_cm") or {}, r.get("knot_rot_deg") or {}
        cv = r.get("curvature") or {}
        fo = r.get("force") or {}
        w.writerow([
            r["size"], r["level"], r["eta"], r["train_seed"], r["execution"], r["state"],
            r["dataset_id"],
            r["policy_id"], r["run_id"], r.get("n_trials"), *(oc.get(o) for o in OUTCOMES),
            r.get("binary_success_rate"), bw.get("low"), bw.get("high"),
            r.get("full_success_rate"), fw.get("low"), fw.get("high"),
            pos.get("mean"), pos.get("std"), rot.get("mean"), rot.get("std"),
            (r.get("command_pos_cm") or {}).get("mean"), fo.get("mean"), fo.get("peak_median"),
            fo.get("peak_max"), (cv.get("pos_err.pearson") or {}).get("statistic"),
            (cv.get("pos_err.spearman") or {}).get("statistic"),
            (cv.get("js.K_mean") or {}).get("js"), (cv.get("js.K_max") or {}).get("js"),
            r.get("reason") or "",
        ])  # fmt: skip
    return buf.getvalue()
