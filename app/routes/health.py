"""/api/health: liveness plus a DB round trip."""

from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import text

from app.deps import QueueDep, SessionDep
from app.schemas import Health

router = APIRouter(prefix="/api", tags=["health"])


@router.get("/health", response_model=Health)
def health(session: SessionDep, queue: QueueDep) -> Health:
    session.execute(text("SELECT 1"))
    return Health(
        status="ok", db="ok", queued=queue.count("queued"), running=queue.count("running")
    )
