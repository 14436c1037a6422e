"""/api/studies: submit a study (JSON or a YAML file), follow its grid, cancel, resume, and
its report as JSON, CSV (one row per cell) or one self-contained HTML file."""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any

from fastapi import APIRouter, Path, Request
from fastapi.responses import HTMLResponse, Response
from pydantic import BaseModel, ConfigDict, ValidationError
from sqlalchemy import select

from app.deps import SessionDep
from app.errors import problem, responses
from app.study_html import js_figure, report_html, success_figure
from control.db import ROW_ID_MAX
from control.models import Study
from control.studies import NameConflict, StudyDefinition, cancel, submit
from control.study_report import StudyStatus, report_csv, study_report, study_status

router = APIRouter(prefix="/api/studies", tags=["studies"])
StudyId = Annotated[int, Path(ge=1, le=ROW_ID_MAX)]
YAML_TYPES = ("application/yaml", "application/x-yaml", "text/yaml", "text/x-yaml")


def inline_schema(model: type[BaseModel]) -> dict[str, Any]:
    """The model's JSON schema with its `$defs` inlined, for an OpenAPI request body that
    lives outside the app's components."""
    schema = model.model_json_schema()
    defs = schema.pop("$defs", {})

    def walk(node: Any) -> Any:
        if isinstance(node, dict):
            ref = node.get("$ref")
            if isinstance(ref, str) and ref.startswith("#/$defs/"):
                return walk(defs[ref.removeprefix("#/$defs/")])
            out = {k: walk(v) for k, v in node.items() if k != "discriminator"}
            if "discriminator" in node:  # its mapping names $defs: keep the property only
                out["discriminator"] = {"propertyName": node["discriminator"]["propertyName"]}
            return out
        if isinstance(node, list):
            return [walk(v) for v in node]
        return node

    return walk(schema)


class StudyPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    name: str
    description: str
    created_at: dt.datetime


class StudySubmitted(BaseModel):
    id: int
    name: str
    created_jobs: int
    reused_jobs: int


def _study_or_404(session: SessionDep, study_id: int) -> Study:
    study = session.get(Study, study_id)
    if study is None:
        raise problem(404, f"study {study_id} not found", ["path", "study_id"])
    return study


def _validation_422(err: ValidationError) -> Exception:
    first = err.errors()[0]
    return problem(422, first["msg"], ["body", *first["loc"]])


def _submit(session: SessionDep, defn: StudyDefinition, request: Request) -> StudySubmitted:
    try:
        sub = submit(session, defn, request.app.state.settings.max_attempts)
    except NameConflict as err:
        raise problem(409, str(err), ["body", "name"]) from err
    except LookupError as err:
        raise problem(422, str(err), ["body", "source", "dataset_id"]) from err
    except ValidationError as err:
        raise _validation_422(err) from err
    session.commit()
    return StudySubmitted(id=sub.study.id, name=sub.study.name, created_jobs=sub.created,
                          reused_jobs=sub.reused)  # fmt: skip


@router.post(
    "",
    response_model=StudySubmitted,
    status_code=201,
    responses=responses(409, 422),
    openapi_extra={"requestBody": {"content": {
        "application/json": {"schema": inline_schema(StudyDefinition)},
        "application/yaml": {"schema": {"type": "string"}},
    }, "required": True}},
)  # fmt: skip
async def create_study(request: Request, session: SessionDep) -> StudySubmitted:
    """A study definition as JSON, or a study file as YAML (content-type application/yaml).
    Submitting a study again queues only the jobs it lacks."""
    ctype = request.headers.get("content-type", "").split(";")[0].strip()
    raw = await request.body()
    try:
        if ctype in YAML_TYPES:
            defn = StudyDefinition.from_yaml(raw.decode())
        else:
            defn = StudyDefinition.model_validate_json(raw or b"{}")
    except ValidationError as err:
        raise _validation_422(err) from err
    except ValueError as err:  # YAML that is not a mapping, or does not parse
        raise problem(422, f"study file: {err}", ["body"]) from err
    return _submit(session, defn, request)


@router.get("", response_model=list[StudyPublic])
def list_studies(session: SessionDep) -> list[StudyPublic]:
    rows = session.scalars(select(Study).order_by(Study.id.desc()))
    return [StudyPublic.model_validate(r) for r in rows]


@router.get("/{study_id}", response_model=StudyStatus, responses=responses(404))
def get_study(study_id: StudyId, session: SessionDep) -> StudyStatus:
    """State plus one entry per cell: size, eta, train seed, dataset, policy, run, stages."""
    return study_status(session, _study_or_404(session, study_id))


def _media(media_type: str, schema: dict[str, Any] | None = None) -> dict[int | str, Any]:
    """A 200 documented as `media_type` (text unless a schema says what it parses to), plus
    the 404."""
    body = schema or {"type": "string"}
    return {200: {"content": {media_type: {"schema": body}}}, **responses(404)}


@router.get(
    "/{study_id}/study.yaml",
    response_class=Response,
    responses=_media("application/yaml", inline_schema(StudyDefinition)),
)
def study_yaml(study_id: StudyId, session: SessionDep) -> Response:
    study = _study_or_404(session, study_id)
    text = StudyDefinition.stored(study.config).to_yaml()
    headers = {"content-disposition": f'attachment; filename="study-{study.id}.yaml"'}
    return Response(text, media_type="application/yaml", headers=headers)


@router.post("/{study_id}/cancel", response_model=StudyStatus, responses=responses(404))
def cancel_study(study_id: StudyId, session: SessionDep) -> StudyStatus:
    study = _study_or_404(session, study_id)
    cancel(session, study)
    session.commit()
    return study_status(session, study)


@router.post("/{study_id}/resume", response_model=StudySubmitted, responses=responses(404, 422))
def resume_study(study_id: StudyId, request: Request, session: SessionDep) -> StudySubmitted:
    """Queue again whatever failed, was cancelled or blocked; finished work is reused."""
    study = _study_or_404(session, study_id)
    return _submit(session, StudyDefinition.stored(study.config), request)


@router.get("/{study_id}/report.json", responses=responses(404))
def report_json(study_id: StudyId, session: SessionDep) -> dict[str, Any]:
    return study_report(session, _study_or_404(session, study_id))


@router.get("/{study_id}/report.csv", response_class=Response, responses=_media("text/csv"))
def report_as_csv(study_id: StudyId, session: SessionDep) -> Response:
    report = study_report(session, _study_or_404(session, study_id))
    return Response(report_csv(report), media_type="text/csv")


@router.get("/{study_id}/report.html", response_class=HTMLResponse, responses=responses(404))
def report_as_html(study_id: StudyId, session: SessionDep) -> HTMLResponse:
    """One file with the figure and tables, plotly inlined: it opens offline."""
    report = study_report(session, _study_or_404(session, study_id))
    return HTMLResponse(report_html(report))


@router.get("/{study_id}/figures.json", responses=responses(404))
def report_figures(study_id: StudyId, session: SessionDep) -> Response:
    """The HTML report's figures as plotly JSON (`fig3`, `js`): the study page draws these, so
    the browser computes nothing and both show the same chart."""
    cells = study_report(session, _study_or_404(session, study_id))["cells"]
    body = f'{{"fig3": {success_figure(cells).to_json()}, "js": {js_figure(cells).to_json()}}}'
    return Response(body, media_type="application/json")
