"""`python -m worker drops --run N [--run M ...]`: does a run's constraint error predict its box
drops? The logistic regression of control/drop_regression.py over the stored trials of each
run, and over the runs pooled, printed as JSON."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict

from control.db import make_session_factory, session_scope
from control.drop_regression import COVARIATES, DropRegression, drop_on_error
from control.models import EvalRun
from control.settings import Settings
from worker.cli_analysis import migrated_engine


def _report(fit: DropRegression | str) -> dict:
    if isinstance(fit, str):
        return {"not_estimable": fit}
    out = asdict(fit)
    out["odds_ratio_per_unit"] = list(fit.odds_ratio)
    return out


def _fit(trials: list, covariate: str) -> DropRegression | str:
    try:
        return drop_on_error(trials, covariate)
    except ValueError as err:
        return str(err)


def _cmd_drops(args: argparse.Namespace) -> int:
    covariates = args.covariate or ["pos_cm_mean", "rot_deg_mean"]
    engine = migrated_engine(Settings())
    if engine is None:
        return 2
    runs: list[dict] = []
    pooled: list = []
    try:
        with session_scope(make_session_factory(engine)) as s:
            for run_id in args.run:
                run = s.get(EvalRun, run_id)
                if run is None:
                    print(f"error: run: evaluation run {run_id} not found", file=sys.stderr)
                    return 2
                trials = [(t.outcome, t.metrics or {}) for t in run.trials]
                pooled += trials
                world = (run.world or {}).get("name")
                fits = {c: _report(_fit(trials, c)) for c in covariates}
                runs.append({"run_id": run_id, "world": world, "n_trials": len(trials), **fits})
    finally:
        engine.dispose()
    result: dict = {"runs": runs}
    if len(runs) > 1:
        result["pooled"] = {c: _report(_fit(pooled, c)) for c in covariates}
    print(json.dumps(result, indent=2))
    return 0


def add_drops_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("drops", help="logistic regression of box drops on the constraint error")
    p.add_argument("--run", type=int, action="append", required=True, help="evaluation run id")
    p.add_argument(
        "--covariate",
        action="append",
        choices=sorted(COVARIATES),
        help="trial metric to regress on (default: pos_cm_mean and rot_deg_mean)",
    )
    p.set_defaults(func=_cmd_drops)
