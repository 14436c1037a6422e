"""episode and trial seeds as 64-bit integers

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-20 15:20:00

A trial's seed is `SeedSequence([run_seed, i]).generate_state(1)[0]`, a uint32: half of them
exceed PostgreSQL's 4-byte INTEGER (SQLite stores any integer in its INTEGER column, so only
PostgreSQL refused them). Episode seeds get the same width.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

COLUMNS = (("eval_trials", False), ("episodes", True))  # (table, seed nullable)


def upgrade() -> None:
    for table, nullable in COLUMNS:
        with op.batch_alter_table(table) as batch:
            batch.alter_column(
                "seed", type_=sa.BigInteger(), existing_type=sa.Integer(),
                existing_nullable=nullable,
            )  # fmt: skip


def downgrade() -> None:
    for table, nullable in COLUMNS:
        with op.batch_alter_table(table) as batch:
            batch.alter_column(
                "seed", type_=sa.Integer(), existing_type=sa.BigInteger(),
                existing_nullable=nullable,
            )  # fmt: skip
