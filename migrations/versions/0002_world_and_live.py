"""world config on datasets, policies and runs; live state of running jobs

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-15 15:40:00

Backfill: before this revision the world was one float, `grip_force_n`, in a scripted
dataset's params (absent meant the 9 N default) and inherited by subsets and perturbed
copies through their parent; runs stored it in params. Each row gets the WorldConfig that
float describes.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

from control.world import WORLDS, resolve_world

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def _world_of_force(force: float | None) -> dict:
    named = next((w for w in WORLDS.values() if w.grip_force_n == force), None)
    world = named or resolve_world("tight-9N", {"gripper.finger_force_n": float(force or 9.0)})
    return world.model_dump(mode="json")


def upgrade() -> None:
    for table in ("datasets", "policies", "eval_runs"):
        with op.batch_alter_table(table) as batch:
            batch.add_column(sa.Column("world", sa.JSON(), nullable=True))
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("live", sa.JSON(), nullable=True))

    conn = op.get_bind()
    meta = sa.MetaData()
    datasets = sa.Table("datasets", meta, autoload_with=conn)
    policies = sa.Table("policies", meta, autoload_with=conn)
    runs = sa.Table("eval_runs", meta, autoload_with=conn)
    rows = {r.id: r for r in conn.execute(sa.select(datasets.c.id, datasets.c.parent_id,
                                                    datasets.c.params))}  # fmt: skip

    def force(ds_id: int | None, depth: int = 0) -> float | None:
        row = rows.get(ds_id)
        if row is None or depth > 100:
            return None
        params = row.params or {}
        if "grip_force_n" in params and params["grip_force_n"] is not None:
            return float(params["grip_force_n"])
        return force(row.parent_id, depth + 1) if row.parent_id else None

    for ds_id in rows:
        world = _world_of_force(force(ds_id))
        conn.execute(datasets.update().where(datasets.c.id == ds_id).values(world=world))
    for pol in conn.execute(sa.select(policies.c.id, policies.c.dataset_id)):
        world = _world_of_force(force(pol.dataset_id))
        conn.execute(policies.update().where(policies.c.id == pol.id).values(world=world))
    for run in conn.execute(sa.select(runs.c.id, runs.c.params)):
        world = _world_of_force((run.params or {}).get("grip_force_n"))
        conn.execute(runs.update().where(runs.c.id == run.id).values(world=world))


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("live")
    for table in ("eval_runs", "policies", "datasets"):
        with op.batch_alter_table(table) as batch:
            batch.drop_column("world")
