"""One error body everywhere: `{"detail": [{"loc": [...], "msg": "...", "type": "..."}]}`.

FastAPI's 422 shape is the model; 400/401/404/405/409/413/429 use it too, so a client (and the
dashboard's `errorText`) reads every error the same way. A 422 never echoes a large input back.
"""

from __future__ import annotations

import json
import re
from typing import Any

from fastapi import FastAPI, HTTPException, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from fastapi.routing import iter_route_contexts
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import compile_path

from control.job_kinds import JOB_KINDS

ECHO_LIMIT = 200  # characters of an offending input a 422 may repeat
TYPES = {
    400: "bad_request",
    401: "unauthorized",
    404: "not_found",
    405: "method_not_allowed",
    409: "conflict",
    413: "too_large",
    429: "rate_limited",
}


class ErrorItem(BaseModel):
    loc: list[str | int]
    msg: str
    type: str
    input: Any = Field(default=None, description="the offending value, when it is small")
    ctx: dict[str, Any] | None = None


class ErrorBody(BaseModel):
    detail: list[ErrorItem]


def item(loc: list[str | int], msg: str, type_: str) -> dict[str, Any]:
    return {"loc": loc, "msg": msg, "type": type_}


def problem(status: int, msg: str, loc: list[str | int] | None = None) -> HTTPException:
    """An HTTPException whose body has the one shape (raise it)."""
    return HTTPException(status, [item(loc or [], msg, TYPES.get(status, "error"))])


def error_response(
    status: int, msg: str, loc: list[str | int] | None = None, headers: dict | None = None
) -> JSONResponse:
    body = {"detail": [item(loc or [], msg, TYPES.get(status, "error"))]}
    return JSONResponse(body, status_code=status, headers=headers)


def responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI `responses` entries for the error codes an operation returns."""
    return {c: {"model": ErrorBody, "description": TYPES.get(c, "error")} for c in codes}


def route_table(app: FastAPI) -> list[tuple[re.Pattern[str], frozenset[str]]]:
    """(path regex, methods) of every route, included routers flattened; built once."""
    table = getattr(app.state, "route_table", None)
    if table is None:
        table = []
        for ctx in iter_route_contexts(app.router.routes):
            if ctx.path and ctx.methods:
                regex, _, _ = compile_path(ctx.path)
                table.append((regex, frozenset(ctx.methods)))
        app.state.route_table = table
    return table


def allowed_methods(app: FastAPI, scope: dict) -> set[str]:
    """Methods of every route matching the path (Starlette names only the first one's)."""
    path = scope.get("path", "")
    methods: set[str] = set()
    for regex, route_methods in route_table(app):
        if regex.match(path):
            methods |= route_methods
    if "GET" in methods:
        methods.add("HEAD")
    if methods:
        methods.add("OPTIONS")
    return methods


def _clean_loc(loc: tuple) -> list[str | int]:
    """A discriminated union puts the tag in the path (body.noop.params.x): drop it, and name
    `kind` when the tag itself is missing or unknown."""
    out = list(loc)
    if len(out) >= 2 and out[0] == "body" and out[1] in JOB_KINDS:
        del out[1]
    return out


def _small(value: Any) -> bool:
    try:
        return len(json.dumps(jsonable_encoder(value), allow_nan=False)) <= ECHO_LIMIT
    except (TypeError, ValueError):
        return False


def validation_items(errors: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for e in errors:
        loc = _clean_loc(tuple(e.get("loc", ())))
        if e.get("type") in ("union_tag_invalid", "union_tag_not_found") and "kind" not in loc:
            loc.append("kind")
        entry = item(loc, str(e.get("msg", "")), str(e.get("type", "value_error")))
        if "input" in e and _small(e["input"]):
            entry["input"] = jsonable_encoder(e["input"])
        if e.get("ctx") and _small(e["ctx"]):
            entry["ctx"] = jsonable_encoder(e["ctx"])
        out.append(entry)
    return out


def document_errors(app: FastAPI) -> None:
    """Every 4xx of every operation is documented as the one JSON error body, whatever the
    operation's own media type (a missing thumbnail is JSON, not a PNG)."""
    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema:
            return app.openapi_schema
        spec = build()
        schemas = spec.setdefault("components", {}).setdefault("schemas", {})
        body = ErrorBody.model_json_schema(ref_template="#/components/schemas/{model}")
        schemas.update(body.pop("$defs", {}))
        schemas["ErrorBody"] = body
        for path in spec.get("paths", {}).values():
            for op in path.values():
                for code, reply in op.get("responses", {}).items():
                    if code.isdigit() and 400 <= int(code) < 500:
                        ref = {"$ref": "#/components/schemas/ErrorBody"}
                        reply["content"] = {"application/json": {"schema": ref}}
        for unused in ("HTTPValidationError", "ValidationError"):
            schemas.pop(unused, None)
        app.openapi_schema = spec
        return spec

    app.openapi = openapi  # type: ignore[method-assign]


def wants_page(request: Request) -> bool:
    """A browser asking for a page (a stale link to a deleted study) gets the error inside the
    app's frame; the API, static files and every other client keep the JSON body."""
    path = request.url.path
    if request.method != "GET" or path.startswith(("/api/", "/static/", "/vendor/")):
        return False
    return "text/html" in request.headers.get("accept", "")


def error_page(
    request: Request, status: int, detail: list[dict[str, Any]], headers: dict | None = None
) -> Response:
    """The error body's messages as a page of the app (frontend/templates/error.html)."""
    kind = TYPES.get(status, "unprocessable" if status == 422 else "error")
    return request.app.state.templates.TemplateResponse(
        request, "error.html", {"status": status, "detail": detail, "kind": kind},
        status_code=status, headers=headers,
    )  # fmt: skip


def install(app: FastAPI) -> None:
    document_errors(app)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> Response:
        detail = validation_items(list(exc.errors()))
        if wants_page(request):
            return error_page(request, 422, detail)
        return JSONResponse({"detail": detail}, status_code=422)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> Response:
        headers = dict(exc.headers or {})
        if exc.status_code == 405:
            headers["Allow"] = ", ".join(sorted(allowed_methods(app, request.scope)))
        if isinstance(exc.detail, list):
            detail = [
                item(list(d.get("loc", [])), str(d.get("msg", "")), d.get("type") or "error")
                for d in exc.detail
            ]
        else:
            msg = str(exc.detail)
            detail = [item([], msg, TYPES.get(exc.status_code, "error"))]
        if wants_page(request):
            return error_page(request, exc.status_code, detail, headers)
        return JSONResponse({"detail": detail}, status_code=exc.status_code, headers=headers)
