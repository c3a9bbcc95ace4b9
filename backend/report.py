"""The printable per-session report: one self-contained HTML page (inline SVG plots, print CSS for A4).

`render_session_report(...) -> str` builds the page from plain data (patient, therapist, session, plan,
metrics, events, samples) so that it can be tested without a server; `backend.outcomes_api` serves it at
`GET /api/v1/sessions/{id}/report`. Everything that comes from a user (names, notes, diagnosis, settings,
event messages) is HTML-escaped. The plots are matplotlib figures rendered to SVG with text kept as text,
so the PDF printed from the browser has selectable, searchable text.

Sections: patient, session (device, mode, controller, state, times), plan, settings (the session's
trajectory, params, virtual patient), outcome metrics (`sim.metrics.METRICS` labels and units), balls, plots
(joint tracking, hand path vs reference path, interaction torque, commands), events.

Imports matplotlib (Agg, through `Figure`, never pyplot: routes run in a thread pool), numpy, `sim.metrics`.
Nothing from the web layer.
"""
from __future__ import annotations

import datetime as dt
import html
import io
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sim.metrics import METRICS

MAX_PLOT_POINTS = 1500        # per line; a 10-minute session at 1 kHz is decimated for the page
MAX_EVENT_ROWS = 400          # events listed on the page (first and last halves)

PRINT_CSS = """
@page { size: A4; margin: 14mm 12mm 16mm 12mm; }
* { box-sizing: border-box; }
body { font-family: "DejaVu Sans", Arial, sans-serif; font-size: 10pt; color: #111; margin: 0 auto;
       max-width: 186mm; line-height: 1.35; font-variant-ligatures: none; }  /* copy-paste keeps "fi" */
h1 { font-size: 16pt; margin: 0 0 2mm 0; }
h2 { font-size: 12pt; margin: 6mm 0 2mm 0; border-bottom: 0.4mm solid #2a5d8f; color: #2a5d8f; }
table { border-collapse: collapse; width: 100%; margin: 1mm 0 2mm 0; }
th, td { text-align: left; padding: 0.8mm 1.5mm; border-bottom: 0.2mm solid #ccc; vertical-align: top; }
th { background: #eef3f8; font-weight: 600; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
.meta { color: #555; font-size: 9pt; }
.grid { display: grid; grid-template-columns: 1fr 1fr; gap: 0 6mm; }
figure { margin: 2mm 0 4mm 0; break-inside: avoid; page-break-inside: avoid; }
figure svg { width: 100%; height: auto; }
figcaption { font-size: 9pt; color: #444; }
tr { break-inside: avoid; page-break-inside: avoid; }
.absent { color: #777; font-style: italic; }
.noprint { margin: 3mm 0; }
@media print { .noprint { display: none; } h2 { break-after: avoid; page-break-after: avoid; } }
"""


def e(value: Any) -> str:
    """HTML-escaped text of any value ('' for None)."""
    return "" if value is None else html.escape(str(value), quote=True)


def _get(obj: Any, name: str, default: Any = None) -> Any:
    if obj is None:
        return default
    if isinstance(obj, Mapping):
        return obj.get(name, default)
    return getattr(obj, name, default)


def _fmt_time(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, str):
        return value
    if isinstance(value, dt.datetime):
        if value.tzinfo is None:
            value = value.replace(tzinfo=dt.UTC)
        return value.astimezone(dt.UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
    return str(value)


def fmt_number(value: Any) -> str:
    """A metric value for people: 4 significant digits, integers as integers."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return ""
        if value == 0:
            return "0"
        return f"{value:.4g}" if abs(value) >= 1e-3 else f"{value:.3e}"
    return str(value)


def _kv_table(rows: Sequence[tuple[str, Any]]) -> str:
    body = "".join(f"<tr><th>{e(k)}</th><td>{e(v)}</td></tr>" for k, v in rows if v not in (None, ""))
    return f"<table>{body}</table>" if body else "<p class='absent'>none</p>"


def _flatten(prefix: str, value: Any, out: list[tuple[str, Any]]) -> None:
    if isinstance(value, Mapping):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif isinstance(value, list) and value and all(isinstance(v, Mapping) for v in value):
        for i, v in enumerate(value):
            _flatten(f"{prefix}[{i}]", v, out)
    else:
        if isinstance(value, (list, tuple)):
            value = ", ".join(fmt_number(v) if isinstance(v, float) else str(v) for v in value)
        elif isinstance(value, float):
            value = fmt_number(value)
        out.append((prefix, value))


# --------------------------------------------------------------------------------------------------- plots

def _columns(samples: Mapping[str, np.ndarray], name: str) -> np.ndarray | None:
    """(N, k) from columns name_0..name_{k-1} (or a 2-D array under `name`)."""
    if name in samples:
        a = np.asarray(samples[name], dtype=float)
        return a[:, None] if a.ndim == 1 else a
    cols = []
    i = 0
    while f"{name}_{i}" in samples:
        cols.append(np.asarray(samples[f"{name}_{i}"], dtype=float))
        i += 1
    return np.stack(cols, axis=1) if cols else None


def _first(samples: Mapping[str, np.ndarray], *names: str) -> tuple[str, np.ndarray] | tuple[None, None]:
    for n in names:
        a = _columns(samples, n)
        if a is not None:
            return n, a
    return None, None


def _svg(fig) -> str:
    buf = io.StringIO()
    fig.savefig(buf, format="svg", bbox_inches="tight")
    text = buf.getvalue()
    start = text.find("<svg")
    return text[start:] if start >= 0 else text


def _figure(n_rows: int, height_per_row_in: float = 1.55):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.2, max(1.8, height_per_row_in * n_rows + 0.5)))
    axes = fig.subplots(n_rows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, axes


def _decimate(n: int) -> slice:
    return slice(None, None, max(1, math.ceil(n / MAX_PLOT_POINTS)))


def plot_svgs(samples: Mapping[str, np.ndarray], joint_names: Sequence[str], actuator_kind: str | None = None
              ) -> list[tuple[str, str]]:
    """(caption, inline SVG) for each plot the samples allow. samples: columns as in
    `backend.runtime.samples` (t_s, q_i, q_d_i, x_ee_i, x0_i, tau_h_i, tau_h_f_i, u_cmd_i, u_applied_i)."""
    import matplotlib

    out: list[tuple[str, str]] = []
    t = _columns(samples, "t_s")
    if t is None or len(t) < 2:
        return out
    t = t[:, 0]
    sl = _decimate(len(t))
    ts = t[sl]

    def jname(i: int) -> str:
        return str(joint_names[i]).replace("_", " ") if i < len(joint_names) else f"joint {i}"

    def label(ax, i: int, unit: str) -> None:
        # the joint as a title inside the panel: long names do not fit beside a short axis
        ax.set_title(jname(i), fontsize=7.5, loc="left", pad=2)
        if unit:
            ax.set_ylabel(unit)

    with matplotlib.rc_context({"svg.fonttype": "none", "font.size": 8, "axes.grid": True, "grid.alpha": 0.3,
                                "lines.linewidth": 1.0, "svg.hashsalt": "exorehab"}):
        q = _columns(samples, "q")
        _, qd = _first(samples, "q_d", "q_ref")
        if q is not None:
            fig, axes = _figure(q.shape[1])
            for i, ax in enumerate(axes):
                ax.plot(ts, np.degrees(q[sl, i]), label="measured q", color="#1f5f9f")
                if qd is not None and qd.shape[1] > i:
                    ax.plot(ts, np.degrees(qd[sl, i]), label="reference q_d", color="#d0661c", linestyle="--")
                label(ax, i, "deg")
            axes[0].legend(loc="upper right", fontsize=7)
            axes[-1].set_xlabel("time (s)")
            out.append(("Joint tracking: measured angle and reference, per joint (deg).", _svg(fig)))

        x = _columns(samples, "x_ee")
        x0 = _columns(samples, "x0")
        if x is not None and x.shape[1] == 3:
            from matplotlib.figure import Figure

            fig = Figure(figsize=(7.2, 3.2))
            ax1, ax2 = fig.subplots(1, 2, gridspec_kw={"wspace": 0.4})
            for ax, (a, b, la, lb) in zip((ax1, ax2), ((0, 2, "x (m)", "z (m)"), (0, 1, "x (m)", "y (m)")),
                                          strict=True):
                if x0 is not None and x0.shape[1] == 3:
                    ax.plot(x0[sl, a], x0[sl, b], color="#d0661c", linestyle="--", label="reference path X0")
                ax.plot(x[sl, a], x[sl, b], color="#1f5f9f", label="hand X")
                ax.plot(x[0, a], x[0, b], "o", color="#1f5f9f", markersize=3)
                ax.set_xlabel(la)
                ax.set_ylabel(lb)
                ax.set_aspect("equal", adjustable="datalim")
            ax1.set_title("side view (x-z)", fontsize=8)
            ax2.set_title("top view (x-y)", fontsize=8)
            ax1.legend(loc="best", fontsize=7)
            out.append(("Hand path against the reference path (world frame of the device, z up; dot = start).",
                        _svg(fig)))

        tau = _columns(samples, "tau_h")
        tau_f = _columns(samples, "tau_h_f")
        if tau is not None:
            fig, axes = _figure(tau.shape[1], 1.3)
            for i, ax in enumerate(axes):
                ax.plot(ts, tau[sl, i], color="#9aa9b8", label="measured tau_h")
                if tau_f is not None and tau_f.shape[1] > i:
                    ax.plot(ts, tau_f[sl, i], color="#1f5f9f", label="filtered")
                label(ax, i, "N m")
            axes[0].legend(loc="upper right", fontsize=7)
            axes[-1].set_xlabel("time (s)")
            out.append(("Interaction torque tau_h per joint (N m): as measured and after the adaptive filter.",
                        _svg(fig)))

        u_cmd = _columns(samples, "u_cmd")
        u_app = _columns(samples, "u_applied")
        if u_cmd is not None or u_app is not None:
            ref = u_cmd if u_cmd is not None else u_app
            unit = "V" if actuator_kind == "valve_voltage" else "N m" if actuator_kind == "motor_torque" else ""
            fig, axes = _figure(ref.shape[1], 1.3)
            for i, ax in enumerate(axes):
                if u_cmd is not None:
                    ax.plot(ts, u_cmd[sl, i], color="#d0661c", label="asked by the controller")
                if u_app is not None and u_app.shape[1] > i:
                    ax.plot(ts, u_app[sl, i], color="#1f5f9f", linestyle="--", label="applied (after safety)")
                label(ax, i, unit)
            axes[0].legend(loc="upper right", fontsize=7)
            axes[-1].set_xlabel("time (s)")
            out.append(("Actuator commands: what the controller asked and what the safety supervisor let through"
                        + (f" ({unit})." if unit else "."), _svg(fig)))
    return out


# -------------------------------------------------------------------------------------------------- report

def _metric_rows(metrics: Mapping[str, Any], joint_names: Sequence[str]) -> str:
    unavailable = metrics.get("unavailable") or {}
    rows = []
    for name, info in METRICS.items():
        if name not in metrics:
            continue
        value = metrics[name]
        unit = "" if info.unit in ("1", "{count}") else info.unit
        if value is None:
            cell = f"<td class='absent' colspan='2'>not computed: {e(unavailable.get(name, 'no data'))}</td>"
        elif info.per_joint and isinstance(value, list):
            parts = ", ".join(
                f"{e(str(joint_names[i]).replace('_', ' ') if i < len(joint_names) else i)} {e(fmt_number(v))}"
            for i, v in enumerate(value))
            cell = f"<td>{parts}</td><td>{e(unit)}</td>"
        else:
            cell = f"<td class='num'>{e(fmt_number(value))}</td><td>{e(unit)}</td>"
        rows.append(f"<tr><th title='{e(info.definition)}'>{e(info.label)}</th>{cell}</tr>")
    return ("<table><tr><th>metric</th><th>value</th><th>unit</th></tr>" + "".join(rows) + "</table>"
            if rows else "<p class='absent'>No metrics (the session has not ended).</p>")


def _ball_rows(balls: Sequence[Mapping[str, Any]]) -> str:
    if not balls:
        return "<p class='absent'>No balls in this session.</p>"
    head = ("<tr><th>ball</th><th>outcome</th><th>shown at (s)</th><th>reaction (s)</th>"
            "<th>time to target (s)</th><th>path ratio</th><th>SPARC</th><th>peaks</th></tr>")
    body = "".join(
        f"<tr><td>{e(b.get('ball'))}</td><td>{e(b.get('outcome'))}</td>"
        + "".join(f"<td class='num'>{e(fmt_number(b.get(k)))}</td>" for k in (
            "spawn_t_s", "reaction_time_s", "time_to_target_s", "path_length_ratio", "sparc", "speed_peaks"))
        + "</tr>" for b in balls)
    return f"<table>{head}{body}</table>"


def _event_rows(events: Sequence[Mapping[str, Any]], users: Mapping[int, str] | None = None) -> str:
    if not events:
        return "<p class='absent'>No events.</p>"
    users = users or {}
    head = "<tr><th>t (s)</th><th>event</th><th>what happened</th><th>by</th></tr>"
    body = []
    shown = list(events)
    if len(shown) > MAX_EVENT_ROWS:
        # the beginning and the end: how it started and how it ended; the full log is in the events download
        cut = len(shown) - MAX_EVENT_ROWS
        shown = shown[:MAX_EVENT_ROWS // 2] + [{"kind": "...", "message": f"{cut} more events not shown"}] \
            + shown[-MAX_EVENT_ROWS // 2:]
    for ev in shown:
        data = ev.get("data") or ev.get("values") or {}
        msg = ev.get("message") or ev.get("cause") or ""
        if not msg and data:
            msg = json.dumps(data, sort_keys=True, default=str)[:200]
        uid = ev.get("user_id")
        by = users.get(uid, f"user {uid}") if uid is not None else ""
        body.append(f"<tr><td class='num'>{e(fmt_number(ev.get('t_s')))}</td><td>{e(ev.get('kind'))}</td>"
                    f"<td>{e(msg)}</td><td>{e(by)}</td></tr>")
    return f"<table>{head}{''.join(body)}</table>"


def render_session_report(*, patient: Any, therapist: Any, session: Any, plan: Any = None,
                          metrics: Mapping[str, Any] | None = None,
                          events: Sequence[Mapping[str, Any]] = (),
                          samples: Mapping[str, np.ndarray] | None = None,
                          joint_names: Sequence[str] | None = None, actuator_kind: str | None = None,
                          users: Mapping[int, str] | None = None,
                          generated_at: dt.datetime | None = None) -> str:
    """The whole report page, HTML5 (UTF-8). Inputs are ORM rows or dicts with the models' field names;
    samples: {column: (N,) array} as `backend.runtime.samples` lays them out (None: no plots);
    users: {user id: name} for the events' "by" column."""
    metrics = metrics or {}
    joint_names = list(joint_names or metrics.get("joint_names") or [])
    sid = _get(session, "id")
    config = _get(session, "config") or {}
    generated_at = generated_at or dt.datetime.now(dt.UTC)

    patient_rows = [
        ("Name", _get(patient, "name")), ("Record number", _get(patient, "record_number")),
        ("Birth date", _get(patient, "birth_date")), ("Sex", _get(patient, "sex")),
        ("Affected side", _get(patient, "affected_side")), ("Diagnosis", _get(patient, "diagnosis")),
        ("Body mass (kg)", fmt_number(_get(patient, "body_mass_kg"))),
        ("Upper arm (mm)", fmt_number(_get(patient, "upper_arm_length_mm"))),
        ("Forearm (mm)", fmt_number(_get(patient, "forearm_length_mm"))),
        ("Chest depth (mm)", fmt_number(_get(patient, "chest_depth_mm"))),
        ("Notes", _get(patient, "notes")),
    ]
    session_rows = [
        ("Session", sid), ("Therapist", _get(therapist, "full_name") or _get(therapist, "username")),
        ("Device", _get(session, "device")), ("Mode", _get(session, "mode")),
        ("Controller", _get(session, "controller") or "default"), ("State", _get(session, "state")),
        ("Reason", _get(session, "fault_reason")),
        ("Created", _fmt_time(_get(session, "created_at"))), ("Started", _fmt_time(_get(session, "started_at"))),
        ("Ended", _fmt_time(_get(session, "ended_at"))), ("Control steps run", _get(session, "steps_run")),
    ]
    plan_html = "<p class='absent'>No training plan linked to this session.</p>"
    if plan is not None:
        plan_rows = [("Plan", _get(plan, "id")), ("Device", _get(plan, "device")), ("Mode", _get(plan, "mode")),
                     ("Controller", _get(plan, "controller") or "default"),
                     ("Sessions prescribed", _get(plan, "sessions_prescribed")), ("Notes", _get(plan, "notes"))]
        _flatten("params", _get(plan, "params") or {}, plan_rows)
        _flatten("trajectory", _get(plan, "trajectory") or {}, plan_rows)
        plan_html = _kv_table(plan_rows)
    settings_rows: list[tuple[str, Any]] = []
    _flatten("", config, settings_rows)

    plots = plot_svgs(samples, joint_names, actuator_kind) if samples else []
    plots_html = "".join(f"<figure>{svg}<figcaption>{e(caption)}</figcaption></figure>" for caption, svg in plots)
    if not plots_html:
        plots_html = "<p class='absent'>No samples on record.</p>"

    title = f"ExoRehab session report - {_get(patient, 'name')} - session {sid}"
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{e(title)}</title>
<style>{PRINT_CSS}</style></head>
<body>
<p class="noprint"><button onclick="window.print()">Print / save as PDF</button></p>
<h1>Training session report</h1>
<p class="meta">ExoRehab &middot; session {e(sid)} &middot; generated {e(_fmt_time(generated_at))}</p>
<div class="grid">
<section><h2>Patient</h2>{_kv_table(patient_rows)}</section>
<section><h2>Session</h2>{_kv_table(session_rows)}</section>
</div>
<section><h2>Training plan</h2>{plan_html}</section>
<section><h2>Settings</h2>{_kv_table(settings_rows)}</section>
<section><h2>Outcome metrics</h2>{_metric_rows(metrics, joint_names)}</section>
<section><h2>Balls</h2>{_ball_rows(metrics.get("balls") or [])}</section>
<section><h2>Plots</h2>{plots_html}</section>
<section><h2>Events</h2>{_event_rows(list(events), users)}</section>
</body></html>
"""
