"""Re-encoding stored sample chunks between the old "zlib" float64 format and the compact one, in batches.

Migration 0005 introduced the compact format (`backend.runtime.samples.COMPRESSION`: each column at its
documented precision, delta coded, byte-shuffled, zstd, with a 20 Hz overview at the head of the payload). It
only adds the `overview_bytes` column: old chunks stay as they are and are read as they are (full decode, no
overview), so that upgrading a clinic's database takes seconds whatever its size. `exo db compact` then
re-encodes them here, `batch` chunks per transaction, oldest session first:

- safe while the service runs: only chunks in another format are touched, a live session writes compact
  chunks only, and each batch commits on its own (an interrupted run loses at most one batch of work and
  resumes where it stopped);
- a session's `log_bytes` is set again from its stored payloads once all its chunks are done (where it was
  set), since the stored size changed.

The downgrade of 0005 calls `recode(..., to_compact=False)` on the migration's connection: the compact chunks
go back to "zlib" float64 rows of the stored values (t_s, ref_t_s and the integer columns bit-exact).

Tables are named by the columns every revision from 0005 on has, so this runs at 0005 and at head alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import sqlalchemy as sa

from backend.runtime.samples import (
    COMPRESSION,
    LEGACY_COMPRESSION,
    decode_chunk,
    encode_chunk,
    encode_chunk_legacy,
    overview_bytes,
)

__all__ = ["RecodeStats", "old_format_chunks", "recode"]

BATCH = 64  # chunks in memory at a time (each at most ~400 kB decoded)

CHUNK = sa.table(
    "session_sample_chunk",
    sa.column("id", sa.Integer),
    sa.column("session_id", sa.Integer),
    sa.column("seq", sa.Integer),
    sa.column("n_samples", sa.Integer),
    sa.column("columns", sa.JSON),
    sa.column("compression", sa.String),
    sa.column("payload", sa.LargeBinary),
    sa.column("overview_bytes", sa.Integer),
)
SESSION = sa.table("session", sa.column("id", sa.Integer), sa.column("log_bytes", sa.Integer))


@dataclass
class RecodeStats:
    """What one `recode` call did: chunks re-encoded, sessions finished, stored bytes before and after (of the
    chunks it re-encoded), and chunks still in the other format when it returned."""

    chunks: int = 0
    sessions: int = 0
    bytes_before: int = 0
    bytes_after: int = 0
    remaining: int = 0


def _other_format(to_compact: bool):
    c = CHUNK.c.compression
    return sa.or_(c.is_(None), c != COMPRESSION) if to_compact else c == COMPRESSION


def old_format_chunks(conn) -> tuple[int, int]:
    """(chunks, sessions) still stored in a format other than the compact one."""
    where = _other_format(True)
    n = conn.execute(sa.select(sa.func.count()).select_from(CHUNK).where(where)).scalar() or 0
    s = conn.execute(sa.select(sa.func.count(sa.distinct(CHUNK.c.session_id))).where(where)).scalar() or 0
    return int(n), int(s)


def _recode_batch(conn, batch: dict[int, tuple[int, int]], to_compact: bool, stats: RecodeStats) -> None:
    rows = conn.execute(
        sa.select(CHUNK.c.id, CHUNK.c.columns, CHUNK.c.compression, CHUNK.c.payload).where(
            CHUNK.c.id.in_(list(batch))
        )
    ).all()
    updates = []
    for cid, cols, comp, payload in rows:
        if (comp == COMPRESSION) == to_compact:  # done meanwhile (another run): leave it
            continue
        first, n = batch[cid]
        arr = decode_chunk(payload, n, len(cols), comp)
        if to_compact:
            blob = encode_chunk(arr, list(cols), first_index=first)
            updates.append({"cid": cid, "c": COMPRESSION, "p": blob, "ov": overview_bytes(blob)})
        else:
            blob = encode_chunk_legacy(arr)
            updates.append({"cid": cid, "c": LEGACY_COMPRESSION, "p": blob, "ov": None})
        stats.bytes_before += len(payload)
        stats.bytes_after += len(blob)
    if updates:
        conn.execute(
            CHUNK.update()
            .where(CHUNK.c.id == sa.bindparam("cid"))
            .values(
                compression=sa.bindparam("c"), payload=sa.bindparam("p"), overview_bytes=sa.bindparam("ov")
            ),
            updates,
        )
        stats.chunks += len(updates)


def _session_todo(conn, sid: int, to_compact: bool) -> list[tuple[int, int, int]]:
    """(chunk id, global index of its first sample, samples) of the session's chunks in the other format."""
    todo, first = [], 0
    for cid, n, comp in conn.execute(
        sa.select(CHUNK.c.id, CHUNK.c.n_samples, CHUNK.c.compression)
        .where(CHUNK.c.session_id == sid)
        .order_by(CHUNK.c.seq)
    ):
        if (comp == COMPRESSION) != to_compact:
            todo.append((cid, first, n))
        first += n
    return todo


def _set_log_bytes(conn, sid: int) -> None:
    size = (
        sa.select(sa.func.coalesce(sa.func.sum(sa.func.length(CHUNK.c.payload)), 0))
        .where(CHUNK.c.session_id == sid)
        .scalar_subquery()
    )
    conn.execute(
        SESSION.update().where(SESSION.c.id == sid, SESSION.c.log_bytes.is_not(None)).values(log_bytes=size)
    )


def recode(
    bind, *, to_compact: bool = True, batch: int = BATCH, max_chunks: int | None = None, progress=None
) -> RecodeStats:
    """Re-encode the chunks not in the target format, session by session, `batch` chunks at a time.

    `bind` is an Engine (each batch its own transaction: the way `exo db compact` runs beside the service) or a
    Connection (everything in the caller's transaction: the migration's downgrade). Stops after about
    `max_chunks` chunks (whole batches) when given. `progress(stats)` is called after each batch."""
    if batch < 1:
        raise ValueError(f"batch must be at least 1 chunk, got {batch}")
    stats = RecodeStats()
    engine = bind if isinstance(bind, sa.engine.Engine) else None

    def run(fn):
        if engine is None:
            return fn(bind)
        with engine.begin() as conn:
            return fn(conn)

    where = _other_format(to_compact)
    sessions = run(
        lambda c: (
            c.execute(sa.select(CHUNK.c.session_id).where(where).distinct().order_by(CHUNK.c.session_id))
            .scalars()
            .all()
        )
    )
    for sid in sessions:
        todo = run(lambda c, sid=sid: _session_todo(c, sid, to_compact))
        for b in range(0, len(todo), batch):
            if max_chunks is not None and stats.chunks >= max_chunks:
                break
            part = {cid: (first, n) for cid, first, n in todo[b : b + batch]}
            run(lambda c, part=part: _recode_batch(c, part, to_compact, stats))
            if progress is not None:
                progress(stats)
        else:
            run(lambda c, sid=sid: _set_log_bytes(c, sid))
            stats.sessions += 1
            continue
        break
    remaining = run(lambda c: c.execute(sa.select(sa.func.count()).select_from(CHUNK).where(where)).scalar())
    stats.remaining = int(remaining or 0)
    return stats
