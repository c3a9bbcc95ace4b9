"""training plan: the game's settings and assist-as-needed

A plan carries the touch-the-ball settings of its sessions (`game`: a time limit per ball, the touch radius...)
and assist-as-needed (`adaptation`, the `[adaptation]` table of `controllers.adaptation`), so that a session
started from the plan adapts its support and guidance as the plan says. Both are JSON and optional (None: the
game's defaults, no adaptation); existing plans keep running as they did.

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-18 13:10:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | Sequence[str] | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("training_plan", schema=None) as batch_op:
        batch_op.add_column(sa.Column("game", sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column("adaptation", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("training_plan", schema=None) as batch_op:
        batch_op.drop_column("adaptation")
        batch_op.drop_column("game")
