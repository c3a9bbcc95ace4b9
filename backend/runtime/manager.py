"""The server's side of live sessions: one `SessionManager` per app, one session process per live session.

- `start(session_id, spec, who)` starts the session process (`backend.runtime.worker.run`) and waits until
  its loop runs. Processes come from multiprocessing's fork server: a fresh interpreter (never a fork of
  the web server, whose threads and event loop it must not inherit) that has loaded and compiled the
  session parts once (`backend.runtime.warm`); each session is a fork of it, so the 1 kHz loop never
  shares the web server's GIL or event loop, starts quickly and shares the loaded code with its siblings.
- `command(session_id, op, ...)` queues a command into the loop (applied at the next step boundary) and
  awaits its answer; a refused command raises `CommandRefused` with the loop's 409/422 and reason.
- `heartbeat(session_id)` and `hand_force(...)` are fire-and-forget.
- `subscribe(session_id)` gives a `Subscriber`: the newest frame only (a slow watcher loses frames; the
  loop never waits for anyone) plus every event and state change, in order.
- `mark_interrupted(sessionmaker)` (at server start) marks sessions left running or paused by a previous
  server as interrupted; their samples stay as written.
- `shutdown()` interrupts every live session and waits for their logs to be flushed.

A reader thread per session receives the process's messages and hands them to the event loop. If the
process dies without its final message, the session is marked faulted here.

Imports the runtime, SQLAlchemy and the models; never FastAPI.
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import multiprocessing as mp
import os
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sqlalchemy import select, update

from backend.core.db import session_scope, utcnow
from backend.core.models import TrainingSession
from backend.runtime.pacing import LatenessStats
from backend.runtime.store import append_event
from sim.session import HAND_FORCE_MAX_N
from sim.session.states import FINAL_STATES, LIVE_STATES

log = logging.getLogger("exorehab.runtime")

HEARTBEAT_MIN_INTERVAL_S = 0.2
#: Session processes ask for this niceness (ahead of the web server and other ordinary processes, which keep
#: running: this is not a real-time class). Granted to root or with CAP_SYS_NICE; otherwise ignored.
DEFAULT_SESSION_NICE = -10
#: ... and first of all the real-time class SCHED_FIFO at this priority (see `worker.raise_priority`).
DEFAULT_SESSION_RT_PRIORITY = 10
#: Live sessions per CPU core the manager accepts: what a core holds with every stream watched and p99 lateness
#: under 5 ms (benchmarks/live_sessions.py: 12 sessions on two cores passed three ramps of four, 10 failed the
#: fourth at 116-147 us of CPU per step; 16 on two cores held once). A clinic's IT can set another figure with
#: EXO_MAX_LIVE_SESSIONS after measuring its own machine.
MAX_LIVE_PER_CORE = 6
#: Environment variables handed to every session process as the server has them when the session starts.
ENV_PREFIX = "EXO_"
START_TIMEOUT_S = 180.0  # the first start waits for the fork server to load and compile everything
COMMAND_TIMEOUT_S = 5.0


class CommandRefused(Exception):
    """The session (or the loop) refused a command: `status` 404/409/422/503 and why."""

    def __init__(self, status: int, detail: str, field: str | None = None) -> None:
        super().__init__(detail)
        self.status = status
        self.detail = detail
        self.field = field


class Subscriber:
    """One watcher of a session's stream. `await next()` -> a JSON text (frame) or a dict (event, state, end)."""

    def __init__(self, max_messages: int = 2000) -> None:
        self.frame: str | None = None
        self.messages: deque = deque(maxlen=max_messages)
        self.wake = asyncio.Event()
        self.frames_dropped = 0
        self.frames_delivered = 0
        self.closed = False

    def push_frame(self, text: str) -> None:
        if self.frame is not None:
            self.frames_dropped += 1
        self.frame = text
        self.wake.set()

    def push(self, msg: dict) -> None:
        self.messages.append(msg)
        self.wake.set()

    async def next(self, timeout_s: float | None = None) -> list:
        """Everything pending: messages first (in order), then the newest frame. Empty list on timeout."""
        if not self.messages and self.frame is None and not self.closed:
            self.wake.clear()
            try:
                await asyncio.wait_for(self.wake.wait(), timeout_s)
            except TimeoutError:
                return []
        out: list = list(self.messages)
        self.messages.clear()
        if self.frame is not None:
            out.append(self.frame)
            self.frame = None
            self.frames_delivered += 1
        return out


@dataclass
class LiveSession:
    session_id: int
    process: Any
    cmd_conn: Any
    up_conn: Any
    state: str = "starting"
    cause: str | None = None  # why the loop ended, as its state message said (before the row has it)
    end_reason: str | None = None  # ... and its end reason and detail (sim.session.states)
    end_detail: dict | None = None
    columns: list[str] = field(default_factory=list)
    pid: int | None = None
    last_frame: str | None = None
    stats: dict = field(default_factory=dict)
    final: dict | None = None
    fatal: dict | None = None
    subscribers: set = field(default_factory=set)
    pending: dict = field(default_factory=dict)
    ready: asyncio.Future | None = None
    ended: asyncio.Event = field(default_factory=asyncio.Event)
    send_lock: threading.Lock = field(default_factory=threading.Lock)
    last_heartbeat: float = 0.0
    started_mono: float = field(default_factory=time.monotonic)
    owner_id: int | None = None  # the patient's therapist, for scoping commands without the database

    def send(self, msg: dict) -> None:
        with self.send_lock:
            self.cmd_conn.send(msg)


class SessionManager:
    def __init__(
        self,
        database_url: str,
        sessionmaker,
        *,
        factories: dict | None = None,
        stream_hz: float = 50.0,
        on_end=None,
        start_method: str | None = None,
        nice: int | None = DEFAULT_SESSION_NICE,
        rt_priority: int | None = DEFAULT_SESSION_RT_PRIORITY,
        max_live: int | None = None,
    ) -> None:
        """`on_end(session_id)`: called in a worker thread once a session's process has gone and its log is
        complete (the outcome metrics are computed there). `start_method`: "forkserver" (default where
        available: sessions fork from a warmed server, see `backend.runtime.warm`) or "spawn". `nice`: the
        CPU priority the session processes ask for (negative: ahead of ordinary processes; None: unchanged);
        `rt_priority`: SCHED_FIFO priority they ask for first (None: no real-time class). `max_live`: sessions
        that may run at once (default `MAX_LIVE_PER_CORE` per core); one more is refused with 503."""
        self.on_end = on_end
        self.nice = nice
        self.rt_priority = rt_priority
        self.max_live = max_live if max_live is not None else MAX_LIVE_PER_CORE * (os.cpu_count() or 1)
        self.database_url = database_url
        self.sessionmaker = sessionmaker
        self.factories = factories
        self.stream_hz = stream_hz
        self.live: dict[int, LiveSession] = {}
        self._ids = itertools.count(1)
        if start_method is None:
            start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        self.start_method = start_method
        self._ctx: Any = mp.get_context(start_method)  # a concrete context: its Process, its Pipe
        if start_method == "forkserver":
            # a clean, single-threaded server process that has loaded and compiled every part once; the
            # parent's __main__ is deliberately not preloaded
            self._ctx.set_forkserver_preload(["backend.runtime._preload"])
        self._loop: asyncio.AbstractEventLoop | None = None
        self._start_locks: dict[int, asyncio.Lock] = {}
        self.finished: dict[int, dict] = {}  # final reports of ended sessions (this server's lifetime)

    # ------------------------------------------------------------------ lifecycle of the manager
    def mark_interrupted(self) -> list[int]:
        """Sessions a previous server left running or paused -> interrupted (their data stays)."""
        ids = []
        with session_scope(self.sessionmaker) as db:
            rows = db.execute(
                select(TrainingSession.id, TrainingSession.state).where(
                    TrainingSession.state.in_(LIVE_STATES)
                )
            ).all()
            for sid, st in rows:
                if sid in self.live:
                    continue
                db.execute(
                    update(TrainingSession)
                    .where(TrainingSession.id == sid)
                    .values(
                        state="interrupted",
                        ended_at=utcnow(),
                        fault_reason="the server stopped while the session was " + st,
                        end_reason="interrupted",
                        end_detail={"cause": "the server stopped while the session was " + st},
                    )
                )
                append_event(
                    db,
                    sid,
                    {
                        "t_s": None,
                        "kind": "state.interrupted",
                        "message": f"marked interrupted at server start (was {st})",
                        "data": {"previous": st},
                    },
                )
                ids.append(sid)
        if ids:
            log.warning("sessions %s were left running by a previous server: marked interrupted", ids)
        return ids

    async def shutdown(self, timeout_s: float = 10.0) -> None:
        """Interrupt every live session; wait for their logs."""
        for live in list(self.live.values()):
            try:
                live.send({"op": "interrupt", "cause": "server shutting down"})
            except (OSError, ValueError):
                pass
        deadline = time.monotonic() + timeout_s
        for live in list(self.live.values()):
            remaining = max(0.1, deadline - time.monotonic())
            try:
                await asyncio.wait_for(live.ended.wait(), remaining)
            except TimeoutError:
                log.error("session %s did not end in time; terminating its process", live.session_id)
                if live.process.pid is not None:
                    live.process.terminate()

    def prepare(self) -> None:
        """Start the fork server now (it warms up in its own process), so the first session starts fast."""
        if self.start_method == "forkserver":
            from multiprocessing import forkserver

            forkserver.ensure_running()

    # ------------------------------------------------------------------ starting
    def is_live(self, session_id: int) -> bool:
        live = self.live.get(session_id)
        return live is not None and not live.ended.is_set()

    async def start(self, session_id: int, spec: dict, who: int | None, owner_id: int | None = None) -> dict:
        """Spawn the session process and wait until its loop runs. Returns {"state", "pid", ...}."""
        self._loop = asyncio.get_running_loop()
        lock = self._start_locks.setdefault(session_id, asyncio.Lock())
        async with lock:
            if self.is_live(session_id):
                raise CommandRefused(409, f"session {session_id} is already {self.live[session_id].state}")
            cmd_r, cmd_w = self._ctx.Pipe(duplex=False)
            up_r, up_w = self._ctx.Pipe(duplex=False)
            from backend.runtime import worker

            running = sum(1 for x in self.live.values() if not x.ended.is_set())
            if running >= self.max_live:
                raise CommandRefused(
                    503,
                    f"{running} sessions are running, the most this server runs at once "
                    f"({self.max_live}): stop one first",
                )
            # the fork server's environment is the one it started with: hand over ExoRehab's settings as they
            # are now (e.g. EXO_BRIDGE_ADDR, which `exo serve --bridge` sets)
            env = {k: v for k, v in os.environ.items() if k.startswith(ENV_PREFIX)}
            options = {
                "factories": self.factories,
                "who": who,
                "stream_hz": self.stream_hz,
                "nice": self.nice,
                "rt_priority": self.rt_priority,
                "env": env,
            }
            proc = self._ctx.Process(
                target=worker.run,
                name=f"exo-session-{session_id}",
                daemon=True,
                args=(session_id, spec, cmd_r, up_w, self.database_url, options),
            )
            live = LiveSession(session_id, proc, cmd_w, up_r, owner_id=owner_id)
            live.ready = self._loop.create_future()
            self.live[session_id] = live
            try:
                await asyncio.to_thread(proc.start)
            except Exception as exc:  # noqa: BLE001 - no process: nothing runs, say so
                del self.live[session_id]
                for conn in (cmd_r, cmd_w, up_r, up_w):
                    conn.close()
                log.error("session %s: could not start its process: %s", session_id, exc)
                raise CommandRefused(503, f"the session process could not start: {exc}") from None
            cmd_r.close()
            up_w.close()
            threading.Thread(
                target=self._reader, args=(live,), name=f"session-{session_id}-reader", daemon=True
            ).start()
            try:
                info = await asyncio.wait_for(asyncio.shield(live.ready), START_TIMEOUT_S)
            except TimeoutError:
                proc.terminate()
                raise CommandRefused(
                    503, f"session {session_id} did not start within {START_TIMEOUT_S:.0f} s"
                ) from None
            return info

    # ------------------------------------------------------------------ commands
    async def command(
        self,
        session_id: int,
        op: str,
        who: int | None = None,
        *,
        t_mono: float | None = None,
        timeout_s: float = COMMAND_TIMEOUT_S,
        **payload,
    ) -> dict:
        live = self.live.get(session_id)
        if live is None or live.ended.is_set():
            raise CommandRefused(409, f"session {session_id} is not running")
        rid = next(self._ids)
        fut = asyncio.get_running_loop().create_future()
        live.pending[rid] = fut
        msg = {
            "op": op,
            "id": rid,
            "who": who,
            "t_mono": t_mono if t_mono is not None else time.monotonic(),
            **payload,
        }
        try:
            live.send(msg)
        except (OSError, ValueError):
            live.pending.pop(rid, None)
            raise CommandRefused(409, f"session {session_id} is not running") from None
        try:
            ok, result = await asyncio.wait_for(fut, timeout_s)
        except TimeoutError:
            raise CommandRefused(
                503, f"session {session_id} did not answer within {timeout_s:.0f} s"
            ) from None
        finally:
            live.pending.pop(rid, None)
        if not ok:
            raise CommandRefused(
                int(result.get("status", 409)), result.get("detail", "refused"), result.get("field")
            )
        if result.get("state") and not live.ended.is_set():
            live.state = result["state"]  # the ack is ahead of the state message that follows it
        return result

    def heartbeat(self, session_id: int) -> None:
        live = self.live.get(session_id)
        if live is None or live.ended.is_set():
            return
        now = time.monotonic()
        if now - live.last_heartbeat < HEARTBEAT_MIN_INTERVAL_S:
            return
        live.last_heartbeat = now
        try:
            live.send({"op": "heartbeat"})
        except (OSError, ValueError):
            pass

    def hand_force(self, session_id: int, force_n, who: int | None) -> None:
        """Validate and forward a hand force (N, world frame); raises CommandRefused(422/409)."""
        try:
            f = np.asarray(force_n, dtype=float).reshape(3)
        except (TypeError, ValueError):
            raise CommandRefused(
                422, "force_n must be a list of three numbers (N, world frame)", "force_n"
            ) from None
        if not np.all(np.isfinite(f)) or float(np.linalg.norm(f)) > HAND_FORCE_MAX_N:
            raise CommandRefused(
                422, f"force_n must be finite with magnitude at most {HAND_FORCE_MAX_N} N", "force_n"
            )
        live = self.live.get(session_id)
        if live is None or live.ended.is_set():
            raise CommandRefused(409, f"session {session_id} is not running")
        try:
            live.send({"op": "hand_force", "force_n": f.tolist(), "who": who})
        except (OSError, ValueError):
            raise CommandRefused(409, f"session {session_id} is not running") from None

    # ------------------------------------------------------------------ watching
    def subscribe(self, session_id: int) -> Subscriber | None:
        live = self.live.get(session_id)
        if live is None or live.ended.is_set():
            return None
        sub = Subscriber()
        live.subscribers.add(sub)
        if live.last_frame is not None:
            sub.push_frame(live.last_frame)
        return sub

    def unsubscribe(self, session_id: int, sub: Subscriber) -> None:
        live = self.live.get(session_id)
        if live is not None:
            live.subscribers.discard(sub)

    def live_info(self, session_id: int) -> dict | None:
        live = self.live.get(session_id)
        if live is None:
            return self.finished.get(session_id)
        return {
            "state": live.state,
            "cause": live.cause,
            "end_reason": live.end_reason,
            "end_detail": live.end_detail,
            "pid": live.pid,
            "stats": _public_stats(live.stats),
            "watchers": len(live.subscribers),
        }

    # ------------------------------------------------------------------ messages from the process
    def _reader(self, live: LiveSession) -> None:
        loop = self._loop
        assert loop is not None, "a session's reader runs only once the manager has started on its event loop"
        while True:
            try:
                msg = live.up_conn.recv()
            except (EOFError, OSError):
                break
            except Exception as exc:  # noqa: BLE001 - an unreadable message must not kill the reader
                log.error("session %s: bad message from the session process: %s", live.session_id, exc)
                continue
            try:
                loop.call_soon_threadsafe(self._on_message, live, msg)
            except RuntimeError:  # the event loop is closed (server exiting)
                break
        live.process.join(5.0)
        try:
            loop.call_soon_threadsafe(self._on_exit, live)
        except RuntimeError:
            self._on_exit_sync(live)

    def _broadcast(self, live: LiveSession, msg: dict) -> None:
        for sub in list(live.subscribers):
            sub.push(msg)

    def _on_message(self, live: LiveSession, msg: tuple) -> None:
        kind = msg[0]
        if kind == "frame":
            live.last_frame = msg[1]
            for sub in list(live.subscribers):
                sub.push_frame(msg[1])
        elif kind == "events":
            for ev in msg[1]:
                self._broadcast(live, {"type": "event", **ev})
        elif kind == "ack":
            fut = live.pending.get(msg[1])
            if fut is not None and not fut.done():
                fut.set_result((msg[2], msg[3]))
        elif kind == "state":
            live.state = msg[1]["state"]
            live.cause = msg[1].get("cause")
            live.end_reason, live.end_detail = msg[1].get("end_reason"), msg[1].get("end_detail")
            self._broadcast(live, {"type": "state", **msg[1]})
        elif kind == "stats":
            live.stats = msg[1]
        elif kind == "ready":
            live.state = msg[1]["state"]
            live.columns = msg[1]["columns"]
            live.pid = msg[1]["pid"]
            if live.ready is not None and not live.ready.done():
                live.ready.set_result(msg[1])
        elif kind == "fatal":
            live.fatal = msg[1]
            log.error("session %s process failed: %s", live.session_id, msg[1].get("message"))
            if live.ready is not None and not live.ready.done():
                status = 422 if msg[1].get("status") == 422 else 503
                live.ready.set_exception(
                    CommandRefused(status, msg[1].get("message", "session failed"), msg[1].get("field"))
                )
        elif kind == "final":
            live.final = msg[1]

    def _on_exit(self, live: LiveSession) -> None:
        self._on_exit_sync(live)
        if self.on_end is not None:
            threading.Thread(
                target=self._call_on_end,
                args=(live.session_id,),
                daemon=True,
                name=f"session-{live.session_id}-end",
            ).start()
        if live.ready is not None and not live.ready.done():
            live.ready.set_exception(CommandRefused(503, "the session process exited before it ran"))
        for fut in live.pending.values():
            if not fut.done():
                fut.set_result((False, {"status": 409, "detail": f"session {live.session_id} has ended"}))
        self._broadcast(live, {"type": "end", "state": live.state})
        for sub in list(live.subscribers):
            sub.closed = True
            sub.wake.set()
        live.ended.set()

    def _call_on_end(self, session_id: int) -> None:
        try:
            self.on_end(session_id)
        except Exception as exc:  # noqa: BLE001 - an end hook must not take the runtime down
            log.error("end hook of session %s failed: %s", session_id, exc)

    def _on_exit_sync(self, live: LiveSession) -> None:
        if self.live.get(live.session_id) is live:
            del self.live[live.session_id]
        clean = live.final is not None and live.final.get("flushed")
        if live.final is not None:
            live.state = live.final.get("state", live.state)
        if not clean or live.state not in FINAL_STATES:
            reason = (live.fatal or {}).get(
                "message"
            ) or f"session process exited (code {live.process.exitcode})"
            log.error("session %s ended uncleanly: %s", live.session_id, reason)
            try:
                with session_scope(self.sessionmaker) as db:
                    row = db.get(TrainingSession, live.session_id)
                    if row is not None and row.state not in FINAL_STATES:
                        row.state = "faulted"
                        row.ended_at = utcnow()
                        row.fault_reason = reason
                        row.end_reason, row.end_detail = "fault", {"cause": reason}
                        append_event(
                            db,
                            live.session_id,
                            {"t_s": None, "kind": "state.faulted", "message": reason, "data": {}},
                        )
                        live.state = "faulted"
            except Exception as exc:  # noqa: BLE001
                log.error("could not mark session %s faulted: %s", live.session_id, exc)
        self.finished[live.session_id] = {
            "state": live.state,
            "pid": live.pid,
            "stats": _public_stats(live.stats),
            "final": live.final,
        }
        for conn in (live.cmd_conn, live.up_conn):
            try:
                conn.close()
            except OSError:
                pass


def _public_stats(stats: dict) -> dict:
    return {k: v for k, v in stats.items() if k != "lateness_hist"}


def merge_lateness(stats_list: list[dict]) -> LatenessStats:
    """One histogram from the `lateness_hist` of several sessions' stats."""
    total = LatenessStats()
    for st in stats_list:
        if st.get("lateness_hist"):
            total.merge(LatenessStats.from_dict(st["lateness_hist"]))
    return total
