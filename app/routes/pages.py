"""Server-rendered dashboard pages (Jinja2). Data beyond the first paint comes from /api."""

from __future__ import annotations

from fastapi import APIRouter, Form, HTTPException, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from sqlalchemy import func, select

from app.deps import SessionDep, SettingsDep
from app.job_params import JOB_PARAMS
from app.models import Dataset, Episode, EvalRun, Job, Policy, Study
from app.security import TOKEN_COOKIE, token_ok

router = APIRouter(include_in_schema=False)


def render(request: Request, template: str, **context: object) -> HTMLResponse:
    templates = request.app.state.templates
    return templates.TemplateResponse(request, template, context)


@router.get("/", response_class=HTMLResponse)
def dashboard(request: Request, session: SessionDep) -> HTMLResponse:
    counts = {
        "datasets": session.scalar(select(func.count(Dataset.id))),
        "policies": session.scalar(select(func.count(Policy.id))),
        "evaluations": session.scalar(select(func.count(EvalRun.id))),
        "studies": session.scalar(select(func.count(Study.id))),
        "jobs": session.scalar(select(func.count(Job.id))),
    }
    return render(request, "index.html", counts=counts, page="home")


@router.get("/jobs", response_class=HTMLResponse)
def jobs_page(request: Request) -> HTMLResponse:
    kinds = sorted(JOB_PARAMS)
    return render(request, "jobs.html", kinds=kinds, page="jobs")


@router.get("/datasets", response_class=HTMLResponse)
def datasets_page(request: Request, session: SessionDep) -> HTMLResponse:
    rows = list(session.scalars(select(Dataset).order_by(Dataset.id.desc())))
    counts = dict(
        session.execute(
            select(Episode.dataset_id, func.count(Episode.id)).group_by(Episode.dataset_id)
        ).all()
    )
    return render(request, "datasets.html", datasets=rows, counts=counts, page="datasets")


@router.get("/datasets/{dataset_id}", response_class=HTMLResponse)
def dataset_page(request: Request, dataset_id: int, session: SessionDep) -> HTMLResponse:
    ds = session.get(Dataset, dataset_id)
    if ds is None:
        raise HTTPException(404, f"dataset {dataset_id} not found")
    return render(request, "dataset_detail.html", ds=ds, episodes=ds.episodes, page="datasets")


@router.get("/training", response_class=HTMLResponse)
def training_page(request: Request, session: SessionDep) -> HTMLResponse:
    rows = list(session.scalars(select(Policy).order_by(Policy.id.desc())))
    datasets = list(session.scalars(select(Dataset).order_by(Dataset.id.desc())))
    return render(request, "training.html", policies=rows, datasets=datasets, page="training")


@router.get("/training/{policy_id}", response_class=HTMLResponse)
def training_run_page(request: Request, policy_id: int, session: SessionDep) -> HTMLResponse:
    policy = session.get(Policy, policy_id)
    if policy is None:
        raise HTTPException(404, f"policy {policy_id} not found")
    return render(request, "training_run.html", policy=policy, page="training")


@router.get("/evaluation", response_class=HTMLResponse)
def evaluation_page(request: Request, session: SessionDep) -> HTMLResponse:
    rows = list(session.scalars(select(EvalRun).order_by(EvalRun.id.desc())))
    policies = list(session.scalars(select(Policy).order_by(Policy.id.desc())))
    return render(request, "evaluation.html", runs=rows, policies=policies, page="evaluation")


@router.get("/evaluation/compare", response_class=HTMLResponse)
def evaluation_compare_page(request: Request, runs: str = "") -> HTMLResponse:
    return render(request, "evaluation_compare.html", run_ids=runs, page="evaluation")


@router.get("/evaluation/{run_id}", response_class=HTMLResponse)
def evaluation_run_page(request: Request, run_id: int, session: SessionDep) -> HTMLResponse:
    run = session.get(EvalRun, run_id)
    if run is None:
        raise HTTPException(404, f"evaluation run {run_id} not found")
    policy = session.get(Policy, run.policy_id) if run.policy_id else None
    return render(request, "evaluation_run.html", run=run, policy=policy, page="evaluation")


@router.get("/studies", response_class=HTMLResponse)
def studies_page(request: Request, session: SessionDep) -> HTMLResponse:
    rows = list(session.scalars(select(Study).order_by(Study.id.desc())))
    return render(request, "studies.html", studies=rows, page="studies")


@router.get("/teleop", response_class=HTMLResponse)
def teleop_page(request: Request) -> HTMLResponse:
    return render(request, "teleop.html", page="teleop")


@router.get("/login", response_class=HTMLResponse)
def login_page(request: Request) -> HTMLResponse:
    return render(request, "login.html", page="login", error=None)


@router.post("/login", response_model=None)
def login(request: Request, settings: SettingsDep, token: str = Form(...)) -> Response:
    if not token_ok(settings, token):
        return render(request, "login.html", page="login", error="invalid token")
    response = RedirectResponse("/", status_code=303)
    response.set_cookie(TOKEN_COOKIE, token, httponly=True, samesite="strict")
    return response
