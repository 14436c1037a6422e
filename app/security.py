"""Token check for mutating requests when the app is reachable beyond loopback.

The token may come as `Authorization: Bearer <token>`, an `X-API-Token` header, or the
`clab_token` cookie that /login sets (so the dashboard's own forms work in a browser).
"""

from __future__ import annotations

import hmac

from fastapi import Request
from fastapi.responses import JSONResponse
from starlette.middleware.base import BaseHTTPMiddleware

from control.settings import Settings

SAFE_METHODS = {"GET", "HEAD", "OPTIONS"}
TOKEN_COOKIE = "clab_token"


def presented_token(request: Request) -> str | None:
    auth = request.headers.get("authorization", "")
    if auth.lower().startswith("bearer "):
        return auth[7:].strip()
    return request.headers.get("x-api-token") or request.cookies.get(TOKEN_COOKIE)


def token_ok(settings: Settings, token: str | None) -> bool:
    if not settings.api_token:
        return False
    return token is not None and hmac.compare_digest(token, settings.api_token)


class TokenMiddleware(BaseHTTPMiddleware):
    async def dispatch(self, request: Request, call_next):  # noqa: ANN001, ANN201
        settings: Settings = request.app.state.settings
        needs = settings.requires_token or settings.api_token is not None
        mutating = request.method not in SAFE_METHODS and request.url.path != "/login"
        if needs and mutating and not token_ok(settings, presented_token(request)):
            return JSONResponse(
                {"detail": "missing or invalid API token (Authorization: Bearer <token>)"},
                status_code=401,
            )
        return await call_next(request)
