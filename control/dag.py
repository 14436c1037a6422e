"""Dependencies between jobs: a job runs only when every job it depends on has succeeded.

A job's `inputs` names params that come from its dependencies' results, as
`{"field": {"job": id, "path": "a.b"}}` (or a list of those for a list field); they are filled
in when the job is claimed, so a study's whole graph can be queued before any dataset or policy
exists. A job whose dependency failed, was cancelled or was blocked becomes `blocked` (with the
reason) and never runs; so does one whose input came back empty (a study cell whose dataset
came up short).
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import exists, select, update
from sqlalchemy.orm import Session, aliased

from control.models import Job, JobDependency, JobState, utcnow

DEAD = (JobState.failed.value, JobState.cancelled.value, JobState.blocked.value)


def ready():  # noqa: ANN201 - SQL expression
    """True for jobs none of whose dependencies is unfinished or dead."""
    dep = aliased(Job)
    pending = (
        select(JobDependency.job_id)
        .join(dep, dep.id == JobDependency.depends_on_id)
        .where(JobDependency.job_id == Job.id, dep.state != JobState.succeeded.value)
    )
    return ~exists(pending)


def block_dependants(s: Session) -> int:
    """Mark queued jobs with a dead dependency `blocked` (transitively); returns how many."""
    total = 0
    while True:
        dep = aliased(Job)
        rows = s.execute(
            select(JobDependency.job_id, dep.id, dep.state)
            .join(dep, dep.id == JobDependency.depends_on_id)
            .join(Job, Job.id == JobDependency.job_id)
            .where(Job.state == JobState.queued.value, dep.state.in_(DEAD))
        ).all()
        if not rows:
            return total
        for job_id, dep_id, dep_state in {r[0]: r for r in rows}.values():
            s.execute(
                update(Job)
                .where(Job.id == job_id, Job.state == JobState.queued.value)
                .values(
                    state=JobState.blocked.value,
                    finished_at=utcnow(),
                    message=f"blocked: job {dep_id} {dep_state}",
                )
                .execution_options(synchronize_session=False)
            )
            total += 1


def _lookup(result: dict[str, Any] | None, path: str) -> Any:
    node: Any = result or {}
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def resolve_inputs(s: Session, job: Job) -> tuple[dict[str, Any], str | None]:
    """The job's params with its inputs filled from its dependencies' results, and the reason
    it cannot run (an input came back empty) or None."""
    params = dict(job.params or {})
    for field, ref in (job.inputs or {}).items():
        refs = ref if isinstance(ref, list) else [ref]
        values = []
        for r in refs:
            dep = s.get(Job, int(r["job"]))
            value = _lookup(dep.result if dep is not None else None, r["path"])
            if value is None:
                why = dep.result.get("reasons", {}).get(r["path"]) if dep and dep.result else None
                return params, why or f"{field}: job {r['job']} produced no {r['path']}"
            values.append(value)
        params[field] = values if isinstance(ref, list) else values[0]
    return params, None


def add_dependencies(s: Session, job_id: int, depends_on: list[int]) -> None:
    for d in sorted(set(depends_on)):
        s.add(JobDependency(job_id=job_id, depends_on_id=d))
