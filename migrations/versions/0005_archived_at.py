"""archived datasets, policies and evaluation runs

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-20 18:20:00

An archived row keeps its files and its dependants but drops out of the lists and the forms'
dropdowns (app/routes/lifecycle.py); NULL means not archived, so every existing row stays listed.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

import control.models

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

TABLES = ("datasets", "policies", "eval_runs")


def upgrade() -> None:
    for table in TABLES:
        with op.batch_alter_table(table) as batch:
            batch.add_column(sa.Column("archived_at", control.models.UTCDateTime(), nullable=True))


def downgrade() -> None:
    for table in reversed(TABLES):
        with op.batch_alter_table(table) as batch:
            batch.drop_column("archived_at")
