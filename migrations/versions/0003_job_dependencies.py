"""job dependencies, study jobs (content keys, inputs from dependencies), blocked state

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-15 16:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("study_id", sa.Integer(), nullable=True))
        batch.add_column(sa.Column("key", sa.String(length=64), nullable=True))
        batch.add_column(sa.Column("inputs", sa.JSON(), nullable=True))
        batch.create_foreign_key(
            "fk_jobs_study_id", "studies", ["study_id"], ["id"], ondelete="SET NULL"
        )
        batch.create_index("ix_jobs_key", ["key"])
        batch.create_index("ix_jobs_study", ["study_id"])
    with op.batch_alter_table("studies") as batch:
        batch.add_column(
            sa.Column("cancel_requested", sa.Boolean(), nullable=False, server_default=sa.false())
        )
    op.create_table(
        "job_dependencies",
        sa.Column("job_id", sa.Integer(), nullable=False),
        sa.Column("depends_on_id", sa.Integer(), nullable=False),
        sa.ForeignKeyConstraint(["job_id"], ["jobs.id"], ondelete="CASCADE"),
        sa.ForeignKeyConstraint(["depends_on_id"], ["jobs.id"], ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("job_id", "depends_on_id"),
    )


def downgrade() -> None:
    op.drop_table("job_dependencies")
    with op.batch_alter_table("studies") as batch:
        batch.drop_column("cancel_requested")
    with op.batch_alter_table("jobs") as batch:
        batch.drop_index("ix_jobs_study")
        batch.drop_index("ix_jobs_key")
        batch.drop_constraint("fk_jobs_study_id", type_="foreignkey")
        batch.drop_column("inputs")
        batch.drop_column("key")
        batch.drop_column("study_id")
