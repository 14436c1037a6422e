"""Server-rendered dashboard pages (Jinja2). Data beyond the first paint comes from /api;
numbers the pages show are computed here or in control, never in the browser."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import APIRouter, Form, HTTPException, Path, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from sqlalchemy import func, select

from app.deps import SessionDep, SettingsDep
from app.errors import problem
from app.routes.evals import parse_ids
from app.security import TOKEN_COOKIE, session_cookie, token_ok
from control.comparison import summarize_across_policies
from control.db import ROW_ID_MAX
from control.job_kinds import JOB_KINDS
from control.models import Dataset, Episode, EvalRun, Job, Policy, Study, listed
from control.policy_config import PRESETS
from control.studies import StudyDefinition
from control.study_report import study_status
from control.world import WORLDS, WorldConfig

router = APIRouter(include_in_schema=False)
PageId = Annotated[int, Path(ge=1, le=ROW_ID_MAX)]


@dataclass(frozen=True)
class WorldView:
    """A row's stored world as pages show it: one label line and the full config."""

    label: str
    config: str  # indented JSON; "" when the row has no world


def world_view(stored: dict[str, Any] | None) -> WorldView:
    """Rows recorded before worlds were stored have none: "unknown"."""
    if not stored:
        return WorldView("unknown", "")
    world = WorldConfig.model_validate(stored)
    return WorldView(world.label(), world.model_dump_json(indent=2))


def render(request: Request, template: str, status: int = 200, **context: object) -> HTMLResponse:
    """`template` with `context`; every page may offer the named worlds in its forms."""
    templates = request.app.state.templates
    return templates.TemplateResponse(
        request, template, {"named_worlds": WORLDS, **context}, status_code=status
    )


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
    kinds = sorted(JOB_KINDS)
    return render(request, "jobs.html", kinds=kinds, page="jobs")


@router.get("/datasets", response_class=HTMLResponse)
def datasets_page(request: Request, session: SessionDep, archived: bool = False) -> HTMLResponse:
    rows = list(session.scalars(listed(Dataset, archived)))
    counts = dict(
        session.execute(
            select(Episode.dataset_id, func.count(Episode.id)).group_by(Episode.dataset_id)
        ).all()
    )
    worlds = {d.id: world_view(d.world) for d in rows}
    return render(
        request, "datasets.html", datasets=rows, counts=counts, worlds=worlds, page="datasets",
        show_archived=archived,
    )  # fmt: skip


@router.get("/datasets/{dataset_id}", response_class=HTMLResponse)
def dataset_page(request: Request, dataset_id: PageId, session: SessionDep) -> HTMLResponse:
    ds = session.get(Dataset, dataset_id)
    if ds is None:
        raise problem(404, f"dataset {dataset_id} not found", ["path", "dataset_id"])
    return render(
        request,
        "dataset_detail.html",
        ds=ds,
        episodes=ds.episodes,
        world=world_view(ds.world),
        page="datasets",
    )


@router.get("/training", response_class=HTMLResponse)
def training_page(request: Request, session: SessionDep, archived: bool = False) -> HTMLResponse:
    rows = list(session.scalars(listed(Policy, archived)))
    datasets = list(session.scalars(select(Dataset).order_by(Dataset.id.desc())))
    worlds = {p.id: world_view(p.world) for p in rows}
    return render(
        request, "training.html", policies=rows, datasets=datasets, worlds=worlds, page="training",
        show_archived=archived,
    )  # fmt: skip


@router.get("/training/{policy_id}", response_class=HTMLResponse)
def training_run_page(request: Request, policy_id: PageId, session: SessionDep) -> HTMLResponse:
    policy = session.get(Policy, policy_id)
    if policy is None:
        raise problem(404, f"policy {policy_id} not found", ["path", "policy_id"])
    return render(
        request, "training_run.html", policy=policy, world=world_view(policy.world), page="training"
    )


@router.get("/evaluation", response_class=HTMLResponse)
def evaluation_page(request: Request, session: SessionDep, archived: bool = False) -> HTMLResponse:
    rows = list(session.scalars(listed(EvalRun, archived)))
    policies = list(session.scalars(select(Policy).order_by(Policy.id.desc())))
    worlds = {r.id: world_view(r.world) for r in rows}
    return render(
        request, "evaluation.html", runs=rows, policies=policies, worlds=worlds, page="evaluation",
        show_archived=archived,
    )  # fmt: skip


@router.get("/evaluation/compare", response_class=HTMLResponse)
def evaluation_compare_page(request: Request, session: SessionDep, runs: str = "") -> HTMLResponse:
    """The curvature table and its across-policy summary line (two analysed runs or more);
    bad ids render an empty table and the page's API call reports them."""
    try:
        ids = parse_ids(runs)
    except HTTPException:
        ids = []
    rows = session.scalars(select(EvalRun).where(EvalRun.id.in_(ids)).order_by(EvalRun.id))
    analysed = [r for r in rows if (r.summary or {}).get("analysis")]
    across = (
        summarize_across_policies([r.summary["analysis"] for r in analysed])
        if len(analysed) >= 2
        else None
    )
    return render(
        request,
        "evaluation_compare.html",
        run_ids=runs,
        analysed=analysed,
        across=across,
        page="evaluation",
    )


@router.get("/evaluation/{run_id}", response_class=HTMLResponse)
def evaluation_run_page(request: Request, run_id: PageId, session: SessionDep) -> HTMLResponse:
    run = session.get(EvalRun, run_id)
    if run is None:
        raise problem(404, f"evaluation run {run_id} not found", ["path", "run_id"])
    policy = session.get(Policy, run.policy_id) if run.policy_id else None
    return render(
        request,
        "evaluation_run.html",
        run=run,
        policy=policy,
        world=world_view(run.world),
        page="evaluation",
    )


@router.get("/studies", response_class=HTMLResponse)
def studies_page(request: Request, session: SessionDep) -> HTMLResponse:
    """The submission form (its defaults are the definition's) and every study with its state."""
    rows = list(session.scalars(select(Study).order_by(Study.id.desc())))
    states = {st.id: study_status(session, st).state for st in rows}
    datasets = list(session.scalars(select(Dataset).order_by(Dataset.id.desc())))
    return render(
        request,
        "studies.html",
        studies=rows,
        states=states,
        datasets=datasets,
        defaults=StudyDefinition(name=f"study-{len(rows) + 1}"),
        presets=PRESETS,
        page="studies",
    )


@router.get("/studies/{study_id}", response_class=HTMLResponse)
def study_page(request: Request, study_id: PageId, session: SessionDep) -> HTMLResponse:
    """The grid at first paint; the page's script keeps it live and draws the report."""
    study = session.get(Study, study_id)
    if study is None:
        raise problem(404, f"study {study_id} not found", ["path", "study_id"])
    return render(
        request, "study_detail.html", study=study, grid=study_status(session, study),
        page="studies",
    )  # fmt: skip


@router.get("/teleop", response_class=HTMLResponse)
def teleop_page(request: Request) -> HTMLResponse:
    return render(request, "teleop.html", page="teleop")


@router.get("/login", response_class=HTMLResponse)
def login_page(request: Request) -> HTMLResponse:
    return render(request, "login.html", page="login", error=None)


@router.post("/login", response_model=None)
def login(
    request: Request, settings: SettingsDep, token: Annotated[str, Form(max_length=1000)]
) -> Response:
    """A right token sets a session cookie (an expiry signed with the token; Secure over
    HTTPS); a wrong one is a 401, and more than CLAB_LOGIN_ATTEMPTS_PER_MINUTE tries from one
    address a 429."""
    client = request.client.host if request.client else "?"
    if not request.app.state.login_limiter.allow(client):
        return render(request, "login.html", 429, page="login", error="too many attempts")
    if not token_ok(settings, token):
        return render(request, "login.html", 401, page="login", error="invalid token")
    response = RedirectResponse("/", status_code=303)
    response.set_cookie(
        TOKEN_COOKIE,
        session_cookie(settings),
        max_age=int(settings.session_hours * 3600),
        httponly=True,
        samesite="strict",
        secure=request.url.scheme == "https",
    )
    return response


@router.post("/logout", response_model=None)
def logout() -> Response:
    response = RedirectResponse("/login", status_code=303)
    response.delete_cookie(TOKEN_COOKIE, httponly=True, samesite="strict")
    return response
