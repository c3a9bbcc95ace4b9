"""Live training sessions: the 1 kHz loop in its own process, its commands, stream and durable logs.

- `loop`: `SessionLoop`, plant + mode + safety supervisor + game, stepped without a clock (tests use it
  directly).
- `worker`: the session process (pacing, command pipe, writer and uplink threads).
- `manager`: the server's `SessionManager` (spawn, commands, stream fan-out, recovery at start-up).
- `store`: chunked sample logs, events, reading them back. `samples`: the column layout and chunk coding.
- `spec`: validating a session's configuration. `pacing`: sleep-until pacing and lateness statistics.

This package never imports FastAPI; `backend.api.sessions` is the HTTP/WebSocket face of it.
"""
