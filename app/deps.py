"""FastAPI dependencies: settings, DB sessions and the queue, all from app.state (no globals)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Request
from sqlalchemy.orm import Session

from control.db import session_scope
from control.queue import JobQueue
from control.settings import Settings


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_queue(request: Request) -> JobQueue:
    return request.app.state.queue


def get_session(request: Request) -> Iterator[Session]:
    """A session for the request. A route that writes commits it itself before returning:
    the teardown runs in another pool thread, and a write lock held until a thread frees up
    stalls every other writer (the 30 s stalls of issue 19).

    `scope="function"` below ends the session before the response is sent: with FastAPI's
    default ("request") the teardown's commit ran after the client already had the answer, so
    a browser following a 201 to the new study's page could read the database before the
    study was in it (a 404 where the grid should be)."""
    with session_scope(request.app.state.sessions) as session:
        yield session


SettingsDep = Annotated[Settings, Depends(get_settings)]
QueueDep = Annotated[JobQueue, Depends(get_queue)]
SessionDep = Annotated[Session, Depends(get_session, scope="function")]
