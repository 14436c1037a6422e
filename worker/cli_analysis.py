"""`python -m worker curvature`: the Kretschmann scalar along one recorded episode;
`python -m worker resummarize STUDY`: a study's run summaries rebuilt from their stored
trials, without rolling anything out again."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from sqlalchemy import Engine, select
from sqlalchemy.orm import Session

from control.db import make_engine, make_session_factory, schema_problem, session_scope
from control.models import EvalRun, Study
from control.settings import Settings
from control.vocab import ACTIONS, TELEOP_LOCK


def _cmd_curvature(args: argparse.Namespace) -> int:
    from worker.analysis.trajectory import episode_curvature
    from worker.data.catalog import DatasetUnavailable, open_dataset

    settings = Settings()
    engine = make_engine(settings.db_url)
    try:
        with session_scope(make_session_factory(engine)) as s:
            _, view, rows = open_dataset(s, settings.data_dir, args.dataset, included_only=False)
            pos = [e.index for e in rows].index(args.episode)
            data = view.episode(pos, keys=[ACTIONS, TELEOP_LOCK])
    except (DatasetUnavailable, ValueError) as err:
        print(f"error: dataset {args.dataset} episode {args.episode}: {err}", file=sys.stderr)
        return 2
    finally:
        engine.dispose()
    out = episode_curvature(np.asarray(data[ACTIONS])[:, :14], data[TELEOP_LOCK])
    out["t"] = (np.arange(len(out["K"])) / 10.0).tolist()
    text = json.dumps(out)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
    else:
        K = np.asarray(out["K"])[np.asarray(out["locked"])]
        print(json.dumps({"samples": len(out["K"]), "locked": int(K.size),
                          "K_mean_locked": float(K.mean()) if K.size else None,
                          "K_max_locked": float(K.max()) if K.size else None}))  # fmt: skip
    return 0


def migrated_engine(settings: Settings) -> Engine | None:
    """The DB's engine, or None after telling the user to migrate (a fresh or older data dir)."""
    if problem := schema_problem(settings.db_url):
        print(f"error: {problem}", file=sys.stderr)
        return None
    return make_engine(settings.db_url)


def _find_study(s: Session, ref: str) -> Study | None:
    """A study by id (digits) or by name."""
    if ref.isdigit():
        return s.get(Study, int(ref))
    return s.scalar(select(Study).where(Study.name == ref))


def _resummarize_run(run: EvalRun, data_dir: Path) -> dict:
    """One run's summary rebuilt from what is stored: a hand-labelled run's from its trials'
    labels (control/hand_labels.relabel), a simulated run's from its trial records
    (worker.evaluation.evaluate.resummarize: force recomputed for records older than its
    filter); its curvature analysis is kept."""
    from control.hand_labels import relabel
    from worker.evaluation.evaluate import resummarize
    from worker.jobs.evaluation import page_summary

    params = run.params or {}
    if params.get("labelled_by_hand"):
        run.summary = relabel(run.summary, [(t.outcome, t.metrics or {}) for t in run.trials])
        return {"status": "relabelled"}
    rel = params.get("out_dir")
    out_dir = (data_dir / rel).resolve() if rel else None
    if out_dir is None or data_dir.resolve() not in out_dir.parents:
        return {"status": "skipped", "reason": "no stored trial records (no out_dir)"}
    if not (out_dir / "summary.json").is_file():
        return {"status": "skipped", "reason": f"no {rel}/summary.json"}
    full = resummarize(out_dir).to_dict()
    summary = page_summary(full)
    if (run.summary or {}).get("analysis"):
        summary["analysis"] = run.summary["analysis"]
    run.summary = summary
    forces = {t["index"]: t["force"] for t in full["trials"]}
    for t in run.trials:  # the trial rows' force columns follow the records
        f = forces.get(t.index)
        if f is not None:
            t.metrics = {**(t.metrics or {}), "f_int_mean": f["f_mean"], "f_int_max": f["f_max"]}
    return {"status": "resummarized"}


def _cmd_resummarize(args: argparse.Namespace) -> int:
    from control.study_report import study_status

    settings = Settings()
    engine = migrated_engine(settings)
    if engine is None:
        return 2
    out: list[dict] = []
    try:
        with session_scope(make_session_factory(engine)) as s:
            study = _find_study(s, args.study)
            if study is None:
                print(f"error: study: {args.study!r} not found (give a study's id or name; "
                      "`GET /api/studies` lists them)", file=sys.stderr)  # fmt: skip
                return 2
            seen: set[int] = set()
            failed = 0
            for cell in study_status(s, study).cells:
                if cell.run_id is None or cell.run_id in seen:
                    continue
                seen.add(cell.run_id)
                run = s.get(EvalRun, cell.run_id)
                row = {"cell": cell.key, "run_id": cell.run_id}
                if run is None:
                    out.append({**row, "status": "skipped", "reason": "run row deleted"})
                    continue
                try:
                    row.update(_resummarize_run(run, settings.data_dir))
                except (OSError, ValueError, KeyError) as err:  # a damaged record: say which
                    failed += 1
                    out.append(
                        {**row, "status": "failed", "reason": f"{type(err).__name__}: {err}"}
                    )
                    continue
                sm = run.summary or {}
                out.append({**row, "counts": sm.get("counts"),
                            "binary_success_rate": sm.get("binary_success_rate")})  # fmt: skip
            result = {"study": study.id, "name": study.name, "runs": out}
    finally:
        engine.dispose()
    if not out:
        print(f"study {result['name']}: no finished evaluation to resummarize", file=sys.stderr)
    print(json.dumps(result, indent=2))
    return 1 if failed else 0


def add_analysis_commands(sub: argparse._SubParsersAction) -> None:
    cv = sub.add_parser("curvature", help="Kretschmann scalar along a recorded episode")
    cv.add_argument("--dataset", type=int, required=True)
    cv.add_argument("--episode", type=int, required=True, help="episode index in the dataset")
    cv.add_argument("--out", default=None, help="write the full series as JSON here")
    cv.set_defaults(func=_cmd_curvature)
    rs = sub.add_parser(
        "resummarize",
        help="rebuild a study's run summaries (and so its report) from the stored trials",
        description="Rebuild every run summary of a study from what its runs stored, without "
        "rolling out again: a simulated run's from its trial records (its force recomputed "
        "where the records predate the current filter), a hand-labelled run's from its labels.",
    )
    rs.add_argument("study", help="the study's id or name")
    rs.set_defaults(func=_cmd_resummarize)
