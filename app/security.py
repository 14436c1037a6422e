"""The guard every request passes first: trusted Host, OPTIONS, body limit, token.

- Host: only the loopback names, the bind address and CLAB_ALLOWED_HOSTS (a DNS-rebinding page
  on another origin cannot reach a loopback app through the victim's browser).
- Token: required for mutating requests when the app is reachable beyond loopback or a token
  is set, and for reads too with CLAB_PROTECT_READS. It may come as `Authorization: Bearer
  <token>`, an `X-API-Token` header, or the session cookie /login sets: the cookie holds an
  expiry and an HMAC of it under the token, never the token itself.
- Body: a request larger than CLAB_MAX_BODY_BYTES is refused with 413 before it is read.
"""

from __future__ import annotations

import hashlib
import hmac
import time
from collections import deque
from dataclasses import dataclass, field

from fastapi import Request
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import RedirectResponse, Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.errors import allowed_methods, error_response
from control.settings import Settings

SAFE_METHODS = {"GET", "HEAD", "OPTIONS"}
TOKEN_COOKIE = "clab_session"
OPEN_PATHS = ("/login", "/logout", "/static/", "/vendor/", "/api/health")


def presented_token(request: Request) -> str | None:
    auth = request.headers.get("authorization", "")
    if auth.lower().startswith("bearer "):
        return auth[7:].strip()
    return request.headers.get("x-api-token")


def token_ok(settings: Settings, token: str | None) -> bool:
    if not settings.api_token:
        return False
    return token is not None and hmac.compare_digest(token, settings.api_token)


def _signature(settings: Settings, expires: int) -> str:
    key = (settings.api_token or "").encode()
    return hmac.new(key, f"session:{expires}".encode(), hashlib.sha256).hexdigest()


def session_cookie(settings: Settings, now: float | None = None) -> str:
    expires = int((now or time.time()) + settings.session_hours * 3600)
    return f"{expires}.{_signature(settings, expires)}"


def session_ok(settings: Settings, cookie: str | None, now: float | None = None) -> bool:
    if not settings.api_token or not cookie or "." not in cookie:
        return False
    expires, _, sig = cookie.partition(".")
    if not expires.isdigit() or int(expires) < (now or time.time()):
        return False
    return hmac.compare_digest(sig, _signature(settings, int(expires)))


def authenticated(request: Request) -> bool:
    """The request carries the token (or a live session). With no token configured the app
    is loopback-only and every caller counts as authenticated."""
    settings: Settings = request.app.state.settings
    if not settings.api_token:
        return True
    return token_ok(settings, presented_token(request)) or session_ok(
        settings, request.cookies.get(TOKEN_COOKIE)
    )


@dataclass
class LoginLimiter:
    """At most `per_minute` login attempts per client address in any 60 s window."""

    per_minute: int
    attempts: dict[str, deque[float]] = field(default_factory=dict)

    def allow(self, client: str, now: float | None = None) -> bool:
        now = time.monotonic() if now is None else now
        window = self.attempts.setdefault(client, deque())
        while window and now - window[0] > 60.0:
            window.popleft()
        if len(window) >= self.per_minute:
            return False
        window.append(now)
        return True


class BodyTooLarge(StarletteHTTPException):
    """Raised from `receive` once the streamed body passes the limit (an HTTPException, so
    FastAPI's body parsing passes it on as the 413 it is)."""

    def __init__(self, limit: int) -> None:
        msg = f"request body over {limit} bytes"
        super().__init__(413, [{"loc": ["body"], "msg": msg, "type": "too_large"}])


def host_name(host_header: str) -> str:
    """`example.org:8000` -> `example.org`; `[::1]:8000` -> `[::1]`."""
    host = host_header.strip().lower()
    if host.startswith("["):
        return host.split("]")[0] + "]"
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


class GuardMiddleware:
    """Pure ASGI (no BaseHTTPMiddleware), so the body limit applies while the body streams."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        request = Request(scope)
        settings: Settings = scope["app"].state.settings
        if host_name(request.headers.get("host", "")) not in settings.trusted_hosts:
            msg = "untrusted Host header (set CLAB_ALLOWED_HOSTS to serve this name)"
            await error_response(400, msg, ["header", "host"])(scope, receive, send)
            return
        refusal = self.auth_refusal(request, settings)
        if refusal is not None:
            await refusal(scope, receive, send)
            return
        if request.method == "OPTIONS":
            methods = allowed_methods(scope["app"], scope)
            if methods:
                reply = Response(status_code=204, headers={"Allow": ", ".join(sorted(methods))})
            else:
                reply = error_response(404, "Not Found")
            await reply(scope, receive, send)
            return
        await self.limited(scope, receive, send, settings.max_body_bytes)

    @staticmethod
    def auth_refusal(request: Request, settings: Settings):  # noqa: ANN205
        path = request.url.path
        if any(path == p or (p.endswith("/") and path.startswith(p)) for p in OPEN_PATHS):
            return None
        needs = settings.requires_token or settings.api_token is not None
        mutating = request.method not in SAFE_METHODS
        if not needs or not (mutating or settings.protect_reads) or authenticated(request):
            return None
        if not mutating and not path.startswith("/api") and path != "/openapi.json":
            return RedirectResponse("/login", status_code=303)
        msg = "missing or invalid API token (Authorization: Bearer <token>)"
        return error_response(401, msg, ["header", "authorization"])

    async def limited(self, scope: Scope, receive: Receive, send: Send, limit: int) -> None:
        length = dict(scope.get("headers") or []).get(b"content-length")
        if length is not None and length.isdigit() and int(length) > limit:
            await error_response(413, f"request body over {limit} bytes")(scope, receive, send)
            return
        seen = 0
        started = False

        async def counting_receive() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    raise BodyTooLarge(limit)
            return message

        async def tracking_send(message: Message) -> None:
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, counting_receive, tracking_send)
        except BodyTooLarge:
            if not started:
                await error_response(413, f"request body over {limit} bytes")(scope, receive, send)
