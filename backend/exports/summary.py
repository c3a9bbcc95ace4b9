"""The printable multi-session summary of a date range, for the physician or the insurer: one self-contained
HTML page (inline SVG, print CSS for A4), in English or Simplified Chinese, built from the pieces of the session
report (`backend.exports.report`: its CSS, strings, number, date and time formats, the patient and plan blocks, the
end reason in words, the metric views, the event words, the SVG axes), so that both read alike.

`render_summary(...) -> str` takes plain data (ORM rows or dicts) and needs no server;
`backend.api.outcomes` serves it at `GET /api/v1/patients/{id}/summary?from=&to=&lang=&tz=`.

The page, in order: the patient and an overview of the range (sessions, how they ended, running time in total and
per mode, repetitions, sessions a week against the plan's); the plans with their prescribed dose and the sessions
done of those prescribed; every session in the range with its dose (running time per mode, the gains a therapist
sets as their time-weighted means, repetitions touched / missed against the target) and why it ended; the key
outcomes over time (charts by date, with the plan's targets as dashed lines, and first against last session);
the clinical scales (FMA-UE, ARAT, MAS per joint) with the change from the first to the last score; the robotic
assessments (ROM per joint, workspace area and volume, the reaching medians) per protocol by date with the change
from the first to the latest (`backend.exports.assessments`; no healthy-adult band: none could be cited); the safety
events; lines for comments and signatures. Dates and times are local (`tz`, named on the page), units the web
app's (mm, degrees). Everything from a user is HTML-escaped.

Imports numpy, `backend.exports.report` and `backend.core.scales`; nothing from the web layer.
"""

from __future__ import annotations

import datetime as dt
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from backend.core.scales import MAS_GRADES, POINTS_RANGE, mas_rank
from backend.exports.report import (
    _W,
    CLINICAL_GAINS,
    DEVICES,
    GAINS,
    MATTER_KINDS,
    METRIC_VIEWS,
    MODES,
    PRINT_CSS,
    STRINGS,
    _axes,
    _change,
    _duration,
    _event_kind,
    _event_text,
    _gain_value,
    _get,
    _kv_table,
    _legend,
    _local,
    _metric_label,
    _metric_value,
    _patient_rows,
    _plan_html,
    _polyline,
    _svg_doc,
    _Tr,
    _user,
    _zone,
    _zone_name,
    e,
    end_reason_text,
    fmt_date,
    fmt_datetime,
    fmt_number,
    fmt_time,
)

#: Events listed under "Safety events": the supervisor's trips and guards, e-stops, faults, interruptions.
SAFETY_KINDS = tuple(k for k in MATTER_KINDS if k.startswith("safety.")) + (
    "safety.pause",
    "state.faulted",
    "state.interrupted",
)
MAX_SAFETY_ROWS = 200
#: Outcomes charted over time (the report's key outcomes that a trend says something about)
TREND_METRICS = (
    "balls_touched",
    "path_rmse_m",
    "time_to_target_s",
    "sparc",
    "rom_deg",
    "patient_work_share_pct",
)

SUMMARY_STRINGS: dict[str, dict[str, str]] = {
    "en": {
        "s_title": "Training summary",
        "s_period": "{a} – {b}",
        "s_generated": "ExoRehab · patient {pid} · generated {when} by {who} · dates and times in {tz}",
        "s_filtered": "Only the sessions {what}: the counts, times and outcomes below cover these alone.",
        "s_filter_mode": "in {mode}",
        "s_filter_device": "on {device}",
        "s_filter_assess": (
            "The robotic assessments are shown whatever the mode: they run with the robot transparent, in no "
            "training mode."
        ),
        "overview": "Overview",
        "period": "Period",
        "n_sessions": "Sessions",
        "n_sessions_v": "{n} ({how})",
        "total_running": "Running time, total",
        "running_by_mode": "Running time by mode",
        "reps_total": "Repetitions (balls)",
        "per_week_v": "{v} a week on average over {w} weeks",
        "per_week": "Sessions a week",
        "prescribed_v": " (prescribed {n})",
        "plans": "Training plans",
        "no_plans": "No training plan.",
        "sessions_h": "Sessions",
        "no_sessions": "No session in this period.",
        "n": "#",
        "dev_mode": "Device · mode",
        "gains_h": "Gains (time-weighted mean)",
        "balls_h": "Balls touched / missed",
        "ended_h": "Why it ended",
        "trends": "Key outcomes over time",
        "first": "First ({when})",
        "last": "Last ({when})",
        "no_trends": "No outcome metrics in this period.",
        "trend_caption": "Per session, by date; dashed: the plan's target.",
        "target": "plan's target",
        "like_with_like": "First and last session on {what}.",
        "scales_h": "Clinical scales",
        "no_scales": "No clinical scale recorded in this period.",
        "scale": "Scale",
        "score": "Score",
        "joint": "Joint",
        "recorded_by": "Recorded by",
        "scale_change": "Change from the first to the last score",
        "safety_h": "Safety events",
        "no_safety": "No safety stop, emergency stop, fault or guard in this period.",
        "session_col": "Session",
        "when": "Date and time",
        "more_safety": "{n} more not shown.",
        "truncated": "Only the first {n} sessions of the period are shown.",
        "physician": "Physician's signature",
        "minutes": "Running time (min)",
        "weeks": "Sessions per week",
        "fma_ue": "FMA-UE (Fugl-Meyer, upper extremity)",
        "arat": "ARAT (Action Research Arm Test)",
        "mas": "MAS (Modified Ashworth)",
        "points_of": "{v} / {max}",
        "mean_of_joints": "mean of the joints",
        "how_completed": "{n} completed",
        "how_stopped": "{n} stopped",
        "how_safety": "{n} safety stop",
        "how_estop": "{n} emergency stop",
        "how_other": "{n} other",
    },
    "zh-CN": {
        "s_title": "训练总结",
        "s_period": "{a} 至 {b}",
        "s_generated": "ExoRehab · 第 {pid} 号患者 · {who} 生成于 {when} · 日期和时间为 {tz}",
        "s_filtered": "仅含{what}的训练：以下次数、时间和结果只统计这些训练。",
        "s_filter_mode": "{mode}",
        "s_filter_device": "在 {device} 上",
        "s_filter_assess": "机器人评估不受模式筛选：评估时机器人为透明模式，不属于任何训练模式。",
        "overview": "概况",
        "period": "期间",
        "n_sessions": "训练次数",
        "n_sessions_v": "{n}（{how}）",
        "total_running": "运行时间合计",
        "running_by_mode": "各模式运行时间",
        "reps_total": "重复次数（球）",
        "per_week_v": "{w} 周内平均每周 {v} 次",
        "per_week": "每周训练次数",
        "prescribed_v": "（处方 {n} 次）",
        "plans": "训练方案",
        "no_plans": "无训练方案。",
        "sessions_h": "训练记录",
        "no_sessions": "此期间没有训练。",
        "n": "编号",
        "dev_mode": "设备 · 模式",
        "gains_h": "参数（时间加权平均）",
        "balls_h": "触球 / 漏球",
        "ended_h": "结束原因",
        "trends": "主要疗效指标变化",
        "first": "首次（{when}）",
        "last": "末次（{when}）",
        "no_trends": "此期间没有疗效指标。",
        "trend_caption": "按日期列出每次训练；虚线为方案目标。",
        "target": "方案目标",
        "like_with_like": "{what}的首次与末次训练。",
        "scales_h": "临床量表",
        "no_scales": "此期间没有记录临床量表。",
        "scale": "量表",
        "score": "评分",
        "joint": "关节",
        "recorded_by": "记录人",
        "scale_change": "首次至末次评分的变化",
        "safety_h": "安全事件",
        "no_safety": "此期间没有安全停止、紧急停止、故障或安全保护。",
        "session_col": "训练",
        "when": "日期和时间",
        "more_safety": "另有 {n} 条未列出。",
        "truncated": "仅列出此期间的前 {n} 次训练。",
        "physician": "医师签名",
        "minutes": "运行时间（分钟）",
        "weeks": "每周训练次数",
        "fma_ue": "FMA-UE（Fugl-Meyer 上肢运动评分）",
        "arat": "ARAT（上肢动作研究测试）",
        "mas": "MAS（改良 Ashworth 量表）",
        "points_of": "{v} / {max}",
        "mean_of_joints": "各关节平均",
        "how_completed": "完成 {n}",
        "how_stopped": "手动结束 {n}",
        "how_safety": "安全停止 {n}",
        "how_estop": "紧急停止 {n}",
        "how_other": "其他 {n}",
    },
}
MAS_JOINT_WORDS = {
    "shoulder": ("shoulder", "肩"),
    "elbow": ("elbow", "肘"),
    "wrist": ("wrist", "腕"),
    "fingers": ("fingers", "手指"),
    "shoulder_adductors": ("shoulder adductors", "肩内收肌"),
    "shoulder_internal_rotators": ("shoulder internal rotators", "肩内旋肌"),
    "elbow_flexors": ("elbow flexors", "屈肘肌"),
    "elbow_extensors": ("elbow extensors", "伸肘肌"),
    "forearm_pronators": ("forearm pronators", "前臂旋前肌"),
    "wrist_flexors": ("wrist flexors", "屈腕肌"),
    "wrist_extensors": ("wrist extensors", "伸腕肌"),
    "finger_flexors": ("finger flexors", "屈指肌"),
}
SUMMARY_CSS = """
table.sessions td, table.sessions th { font-size: 8.5pt; padding: 0.5mm 1.2mm; }
table.sessions td.why { max-width: 52mm; }
table.sessions td.nw { white-space: nowrap; }
.small { font-size: 8.5pt; }
"""


def _tr(lang: str) -> _Tr:
    tr = _Tr(lang)
    tr.s = {**STRINGS[lang], **SUMMARY_STRINGS[lang]}
    return tr


def _colon(tr: _Tr) -> str:
    return "：" if tr.zh else ": "


def _sep(tr: _Tr) -> str:
    return "；" if tr.zh else "; "


def _gains_brief(dose: Mapping[str, Any] | None) -> str:
    """The gains a therapist sets, compact: "K1 650 N/m; F_g (0, 0, 8) N"."""
    gains = (dose or {}).get("gains") or {}
    parts = []
    for name in CLINICAL_GAINS:
        g = gains.get(name)
        if not isinstance(g, Mapping):
            continue
        symbol, unit = GAINS[name][0] or ("support" if name == "support_pct" else name), GAINS[name][1]
        value = _gain_value(g.get("mean"))
        parts.append(
            f"{symbol} {value}{unit}" if unit == "%" else f"{symbol} {value}" + (f" {unit}" if unit else "")
        )
    return "; ".join(parts) or "—"


def _running_brief(dose: Mapping[str, Any] | None, tr: _Tr) -> str:
    if not dose:
        return "—"
    by_mode = dose.get("running_s_by_mode") or {}
    text = _duration(dose.get("running_s"), tr)
    if len(by_mode) > 1:
        text += (
            ("（" if tr.zh else " (")
            + _sep(tr).join(f"{tr.pick(MODES.get(m), m)} {_duration(s, tr)}" for m, s in by_mode.items())
            + ("）" if tr.zh else ")")
        )
    return text


def _scale_value(row: Any) -> str:
    if _get(row, "scale") == "mas":
        return str(_get(row, "grade") if _get(row, "grade") is not None else _get(row, "value"))
    v = _get(row, "points") if _get(row, "points") is not None else _get(row, "value")
    return f"{v} / {POINTS_RANGE[_get(row, 'scale')][1]}"


def _scale_number(row: Any) -> float | None:
    """Points, or the MAS grade's rank (0-5) for ordering; None when it has neither."""
    if _get(row, "scale") == "mas":
        grade = _get(row, "grade") if _get(row, "grade") is not None else _get(row, "value")
        return float(mas_rank(str(grade))) if str(grade) in MAS_GRADES else None
    v = _get(row, "points") if _get(row, "points") is not None else _get(row, "value")
    return float(v) if isinstance(v, (int, float)) else None


def _joint_words(joint: Any, tr: _Tr) -> str:
    return tr.pick(MAS_JOINT_WORDS.get(str(joint)), str(joint).replace("_", " ")) if joint else ""


def _scalar(v: Any) -> float | None:
    if isinstance(v, list):
        xs = [x for x in v if isinstance(x, (int, float)) and math.isfinite(x)]
        return sum(xs) / len(xs) if xs else None
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


# ------------------------------------------------------------------------------------------ charts by date


def _day(t: dt.datetime | dt.date, zone: dt.tzinfo) -> float:
    """Days since the epoch (local), the x of the charts."""
    if isinstance(t, dt.datetime):
        local = _local(t, zone)
        return (local.replace(tzinfo=None) - dt.datetime(1970, 1, 1)).total_seconds() / 86400.0
    return float((t - dt.date(1970, 1, 1)).days) + 0.5


def _date_ticks(a: float, b: float, n: int = 6) -> list[float]:
    span = max(1.0, b - a)
    step = next(s for s in (1, 2, 7, 14, 28, 56, 91, 182, 365, 730, 1825) if span / s <= n)
    first = (
        math.ceil(a / step) * step if step < 7 else math.ceil((a - 3) / step) * step + 3
    )  # weeks from Monday
    out: list[float] = []
    v = first
    while v <= b + 1e-9 and len(out) < 20:
        if v >= a - 1e-9:
            out.append(v)
        v += step
    return out


def _date_label(x: float, tr: _Tr) -> str:
    d = dt.date(1970, 1, 1) + dt.timedelta(days=int(math.floor(x)))
    return d.strftime("%m-%d") if tr.zh else f"{d.day} {d.strftime('%b')}"


def _date_panels(xlim: tuple[float, float], panels: list[dict[str, Any]], tr: _Tr) -> str:
    """Stacked panels over a shared date axis; each panel: title, unit, series [(xs, ys, label, color, dashed,
    points)], optional y labels {value: text} (MAS grades)."""
    top, panel_h, gap, bottom = 18.0, 58.0, 28.0, 24.0
    x0, w = 58.0, _W - 58.0 - 8.0
    height = top + len(panels) * panel_h + (len(panels) - 1) * gap + bottom
    out = []
    ticks = _date_ticks(*xlim)
    for k, p in enumerate(panels):
        y0 = top + k * (panel_h + gap)
        ys = [y for s in p["series"] for y in s[1] if y is not None and math.isfinite(y)]
        lo, hi = (min(ys), max(ys)) if ys else (0.0, 1.0)
        if p.get("ylim"):
            lo, hi = p["ylim"]
        elif hi - lo < 1e-9:
            lo, hi = lo - 1.0, hi + 1.0
        else:
            pad = 0.08 * (hi - lo)
            lo, hi = lo - pad, hi + pad
        svg, fx, fy = _axes(x0, y0, w, panel_h, xlim, (lo, hi), False, title=p["title"])
        if p.get("ylabels"):  # category labels (MAS grades) instead of the numeric ticks
            svg = re.sub(r'<text [^>]*text-anchor="end">[^<]*</text>', "", svg)
        out.append(svg)
        for v in ticks:
            px = float(fx(v))
            out.append(
                f'<text x="{px:.1f}" y="{y0 + panel_h + 11:.1f}" font-size="8.5" text-anchor="middle">'
                f"{e(_date_label(v, tr))}</text>"
            )
        if p.get("ylabels"):
            for v, label in p["ylabels"].items():
                out.append(
                    f'<text x="{x0 - 4:.1f}" y="{float(fy(v)) + 3:.1f}" font-size="8.5" text-anchor="end"'
                    f' fill="#555555">{e(label)}</text>'
                )
        legend = []
        for xs, yv, label, color, dashed, points in p["series"]:
            xa = np.array(xs, dtype=float)
            ya = np.array([math.nan if y is None else y for y in yv], dtype=float)
            out.append(_polyline(fx(xa), fy(ya), color, dashed=dashed, width=1.3))
            if points:
                out.extend(
                    f'<circle cx="{float(fx(x)):.1f}" cy="{float(fy(y)):.1f}" r="2.2" fill="{color}"/>'
                    for x, y in zip(xa.tolist(), ya.tolist(), strict=True)
                    if math.isfinite(y)
                )
            legend.append((label, color, dashed))
        if len(legend) > 1:
            out.append(_legend(legend, x0 + w, y0))
    return _svg_doc(height, "".join(out))


PALETTE = ("#1f5f9f", "#d0661c", "#2e7d32", "#7b3fa0", "#b3261e", "#00838f")


def _trend_svg(
    sessions: Sequence[Mapping[str, Any]],
    scales: Sequence[Any],
    plans: Mapping[int, Any],
    xlim: tuple[float, float],
    zone: dt.tzinfo,
    tr: _Tr,
) -> str:
    panels: list[dict[str, Any]] = []
    xs = [_day(_get(s["session"], "started_at"), zone) for s in sessions]
    # the dose against the plan's targets
    minutes = [(_get(s["session"], "dose") or {}).get("running_s") for s in sessions]
    minutes = [m / 60.0 if isinstance(m, (int, float)) else None for m in minutes]
    target_min = [_get(plans.get(_get(s["session"], "plan_id")), "minutes_per_session") for s in sessions]
    if any(m is not None for m in minutes):
        series = [(xs, minutes, tr("minutes"), PALETTE[0], False, True)]
        if any(t is not None for t in target_min):
            series.append((xs, target_min, tr("target"), "#555555", True, False))
        panels.append({"title": tr("minutes"), "series": series})
    for name in TREND_METRICS:
        ys = [_scalar((s["metrics"] or {}).get(name)) for s in sessions]
        if not any(y is not None for y in ys):
            continue
        _, _, unit, scale, _, better = METRIC_VIEWS[name]
        ys = [y * scale if y is not None else None for y in ys]
        title = _metric_label(name, tr) + (f" ({unit})" if unit else "")
        if isinstance(
            next(
                (s["metrics"] or {}).get(name) for s in sessions if (s["metrics"] or {}).get(name) is not None
            ),
            list,
        ):
            title += f"，{tr('mean_of_joints')}" if tr.zh else f", {tr('mean_of_joints')}"
        title += " ↑" if better == "higher" else " ↓" if better == "lower" else ""
        series = [(xs, ys, _metric_label(name, tr), PALETTE[len(panels) % len(PALETTE)], False, True)]
        if name == "balls_touched":
            target = [_get(plans.get(_get(s["session"], "plan_id")), "target_repetitions") for s in sessions]
            if any(t is not None for t in target):
                series.append((xs, target, tr("target"), "#555555", True, False))
        panels.append({"title": title, "series": series})
    # the clinical scales on the same dates
    for scale_name in ("fma_ue", "arat"):
        rows = [r for r in scales if _get(r, "scale") == scale_name]
        if rows:
            lo, hi = POINTS_RANGE[scale_name]
            panels.append(
                {
                    "title": tr(scale_name) + " ↑",
                    "ylim": (lo, hi),
                    "series": [
                        (
                            [_day(_get(r, "assessed_on"), zone) for r in rows],
                            [_scale_number(r) for r in rows],
                            tr(scale_name),
                            "#2e7d32",
                            False,
                            True,
                        )
                    ],
                }
            )
    mas = [r for r in scales if _get(r, "scale") == "mas"]
    if mas:
        series = []
        for i, joint in enumerate(dict.fromkeys(_get(r, "joint") for r in mas)):
            rows = [r for r in mas if _get(r, "joint") == joint]
            series.append(
                (
                    [_day(_get(r, "assessed_on"), zone) for r in rows],
                    [_scale_number(r) for r in rows],
                    _joint_words(joint, tr),
                    PALETTE[i % len(PALETTE)],
                    False,
                    True,
                )
            )
        panels.append(
            {
                "title": tr("mas") + " ↓",
                "ylim": (-0.3, 5.3),
                "series": series,
                "ylabels": {float(i): g for i, g in enumerate(MAS_GRADES)},
            }
        )
    return _date_panels(xlim, panels, tr) if panels else ""


# ---------------------------------------------------------------------------------------------- sections


_MODE_WORDS = {**MODES, "assessment": ("robotic assessment", "机器人评估")}


def _is_assessment(session: Any) -> bool:
    return bool((_get(session, "config") or {}).get("assessment"))


def _overview_rows(
    sessions: Sequence[Mapping[str, Any]], plans: Sequence[Any], date_from: dt.date, date_to: dt.date, tr: _Tr
) -> list[tuple[str, Any]]:
    n = len(sessions)
    reasons: dict[str, int] = {}
    for s in sessions:
        r = _get(s["session"], "end_reason") or "other"
        key = r if r in ("completed", "stopped", "safety_stop", "estop") else "other"
        reasons[key] = reasons.get(key, 0) + 1
    how_keys = {
        "completed": "how_completed",
        "stopped": "how_stopped",
        "safety_stop": "how_safety",
        "estop": "how_estop",
        "other": "how_other",
    }
    how = ("，" if tr.zh else ", ").join(tr(how_keys[k], n=v) for k, v in reasons.items())
    doses = [_get(s["session"], "dose") or {} for s in sessions]
    running = sum(d.get("running_s") or 0.0 for d in doses)
    by_mode: dict[str, float] = {}
    for s, d in zip(sessions, doses, strict=True):
        if _is_assessment(s["session"]):  # an assessment's running time is the assessment's, not a mode's
            by_mode["assessment"] = by_mode.get("assessment", 0.0) + (d.get("running_s") or 0.0)
            continue
        for m, secs in (d.get("running_s_by_mode") or {}).items():
            by_mode[m] = by_mode.get(m, 0.0) + (secs or 0.0)
    touched = sum(d.get("balls_touched") or 0 for d in doses)
    missed = sum(d.get("balls_missed") or 0 for d in doses)
    weeks = max(1.0, ((date_to - date_from).days + 1) / 7.0)
    per_week = tr("per_week_v", v=fmt_number(round(n / weeks, 1)), w=fmt_number(round(weeks, 1)))
    prescribed = sorted({_get(p, "sessions_per_week") for p in plans if _get(p, "sessions_per_week")})
    if prescribed:
        per_week += tr("prescribed_v", n=" / ".join(str(v) for v in prescribed))
    return [
        (tr("period"), tr("s_period", a=fmt_date(date_from, tr), b=fmt_date(date_to, tr))),
        (tr("n_sessions"), tr("n_sessions_v", n=n, how=how) if n else "0"),
        (tr("total_running"), _duration(running, tr) if n else "—"),
        (
            tr("running_by_mode"),
            _sep(tr).join(f"{tr.pick(_MODE_WORDS.get(m), m)} {_duration(s, tr)}" for m, s in by_mode.items())
            or "—",
        ),
        (tr("reps_total"), tr("reps_line", t=touched, m=missed) if n else "—"),
        (tr("per_week"), per_week if n else "—"),
    ]


def _sessions_table(
    sessions: Sequence[Mapping[str, Any]],
    plans: Mapping[int, Any],
    users: Mapping[int, str],
    tr: _Tr,
    zone: dt.tzinfo,
) -> str:
    if not sessions:
        return f"<p class='absent'>{e(tr('no_sessions'))}</p>"
    head = (
        f"<tr><th class='num'>{e(tr('n'))}</th><th>{e(tr('date'))}</th><th>{e(tr('time'))}</th>"
        f"<th>{e(tr('dev_mode'))}</th><th>{e(tr('running_time'))}</th><th>{e(tr('gains_h'))}</th>"
        f"<th class='num'>{e(tr('balls_h'))}</th><th>{e(tr('ended_h'))}</th></tr>"
    )
    body = []
    for s in sessions:
        row = s["session"]
        plan = plans.get(_get(row, "plan_id"))
        dose = _get(row, "dose") or None
        started, ended = _get(row, "started_at"), _get(row, "ended_at")
        balls = "—"
        if dose:
            balls = f"{dose.get('balls_touched', 0)} / {dose.get('balls_missed', 0)}"
            if _get(plan, "target_repetitions"):
                balls += tr("reps_target", n=_get(plan, "target_repetitions"))
        device = tr.pick(DEVICES.get(_get(row, "device")), _get(row, "device"))
        mode = tr.pick(MODES.get(_get(row, "mode")), _get(row, "mode"))
        if _is_assessment(row):  # not a training: its protocol, and no balls
            from backend.exports.assessments import protocol_of, protocol_words

            mode = f"{tr.pick(_MODE_WORDS['assessment'])}{_colon(tr)}{protocol_words(protocol_of(row), tr)}"
            balls = "—"
        body.append(
            f"<tr><td class='num'>{e(_get(row, 'id'))}</td><td class='nw'>{e(fmt_date(started, tr, zone))}</td>"
            f"<td class='nw'>{e(fmt_time(started, zone))}–{e(fmt_time(ended, zone))}</td><td>{e(device)} · {e(mode)}</td>"
            f"<td>{e(_running_brief(dose, tr))}</td><td>{e(_gains_brief(dose))}</td><td class='num'>{e(balls)}</td>"
            f"<td class='why'>{e(end_reason_text(row, tr, plan, users))}</td></tr>"
        )
    return f"<table class='sessions'>{head}{''.join(body)}</table>"


def _first_last_table(sessions: Sequence[Mapping[str, Any]], tr: _Tr, zone: dt.tzinfo) -> str:
    with_metrics = [s for s in sessions if s.get("metrics")]
    if len(with_metrics) < 1:
        return ""
    # like with like: the device and mode most sessions ran in
    kinds = [(_get(s["session"], "device"), _get(s["session"], "mode")) for s in with_metrics]
    kind = max(dict.fromkeys(kinds), key=kinds.count)
    with_metrics = [s for s, k in zip(with_metrics, kinds, strict=True) if k == kind]
    first, last = with_metrics[0], with_metrics[-1]
    what = f"{tr.pick(DEVICES.get(kind[0]), kind[0])} · {tr.pick(MODES.get(kind[1]), kind[1])}"
    when = [fmt_date(_get(x["session"], "started_at"), tr, zone) for x in (first, last)]
    rows = []
    for name in (
        "balls_touched",
        "time_to_target_s",
        "path_rmse_m",
        "max_path_deviation_m",
        "rom_deg",
        "sparc",
        "path_length_ratio",
        "patient_work_share_pct",
    ):
        a, b = first["metrics"].get(name), last["metrics"].get(name)
        if a is None and b is None:
            continue
        label = _metric_label(name, tr) + (
            (f"（{tr('mean_joints')}）" if tr.zh else f" ({tr('mean_joints')})")
            if isinstance(a if a is not None else b, list)
            else ""
        )
        va = _metric_value(name, a, tr, per_joint_mean=True) if a is not None else "—"
        vb = _metric_value(name, b, tr, per_joint_mean=True) if b is not None else "—"
        change = _change(name, b, a, tr) if first is not last else ""
        rows.append(
            f"<tr><td>{e(label)}</td><td class='num'>{e(va)}</td><td class='num'>{e(vb)}</td>"
            f"<td class='num'>{change}</td></tr>"
        )
    if not rows:
        return ""
    return (
        f"<p class='meta'>{e(tr('like_with_like', what=what))}</p>"
        f"<table><tr><th>{e(tr('metric'))}</th><th class='num'>{e(tr('first', when=when[0]))}</th>"
        f"<th class='num'>{e(tr('last', when=when[1]))}</th><th class='num'>{e(tr('change'))}</th></tr>"
        f"{''.join(rows)}</table>"
    )


def _scales_html(scales: Sequence[Any], users: Mapping[int, str], tr: _Tr) -> str:
    if not scales:
        return f"<p class='absent'>{e(tr('no_scales'))}</p>"
    head = (
        f"<tr><th>{e(tr('date'))}</th><th>{e(tr('scale'))}</th><th>{e(tr('joint'))}</th>"
        f"<th class='num'>{e(tr('score'))}</th><th>{e(tr('recorded_by'))}</th><th>{e(tr('notes'))}</th></tr>"
    )
    body = "".join(
        f"<tr><td>{e(fmt_date(_get(r, 'assessed_on'), tr))}</td><td>{e(tr(_get(r, 'scale')))}</td>"
        f"<td>{e(_joint_words(_get(r, 'joint'), tr))}</td><td class='num'>{e(_scale_value(r))}</td>"
        f"<td>{e(_user(_get(r, 'recorded_by_id'), users, tr))}</td><td>{e(_get(r, 'note') or '')}</td></tr>"
        for r in scales
    )
    # first -> last per scale (and joint)
    groups: dict[tuple[str, str], list[Any]] = {}
    for r in scales:
        groups.setdefault((_get(r, "scale"), _get(r, "joint") or ""), []).append(r)
    changes = []
    for (scale, joint), rows in groups.items():
        if len(rows) < 2:
            continue
        a, b = rows[0], rows[-1]
        what = tr(scale) + (f" · {_joint_words(joint, tr)}" if joint else "")
        na, nb = _scale_number(a), _scale_number(b)
        cls = ""
        if na is not None and nb is not None and na != nb:
            better = (nb > na) == (scale != "mas")
            cls = "better" if better else "worse"
        word = f"（{tr(cls)}）" if cls and tr.zh else f" ({tr(cls)})" if cls else ""
        changes.append(
            f"<li>{e(what)}{_colon(tr)}{e(_scale_value(a))} ({e(fmt_date(_get(a, 'assessed_on'), tr))}) → "
            f"<span class='{cls}'>{e(_scale_value(b))}{e(word)}</span> "
            f"({e(fmt_date(_get(b, 'assessed_on'), tr))})</li>"
        )
    change_html = (
        f"<h3>{e(tr('scale_change'))}</h3><ul class='small'>{''.join(changes)}</ul>" if changes else ""
    )
    return f"<table>{head}{body}</table>{change_html}"


def _safety_html(
    events: Sequence[Mapping[str, Any]], users: Mapping[int, str], tr: _Tr, zone: dt.tzinfo
) -> str:
    if not events:
        return f"<p class='absent'>{e(tr('no_safety'))}</p>"
    head = (
        f"<tr><th>{e(tr('when'))}</th><th class='num'>{e(tr('session_col'))}</th><th>{e(tr('event'))}</th>"
        f"<th>{e(tr('what'))}</th><th>{e(tr('by'))}</th></tr>"
    )
    body = "".join(
        f"<tr><td>{e(fmt_datetime(ev.get('at') or ev.get('created_at'), tr, zone))}</td><td class='num'>{e(ev.get('session_id'))}</td>"
        f"<td>{e(_event_kind(ev.get('kind'), tr))}</td><td>{e(_event_text(ev, tr))}</td>"
        f"<td>{e(_user(ev.get('user_id'), users, tr))}</td></tr>"
        for ev in events[:MAX_SAFETY_ROWS]
    )
    more = len(events) - MAX_SAFETY_ROWS
    tail = f"<p class='meta'>{e(tr('more_safety', n=more))}</p>" if more > 0 else ""
    return f"<table>{head}{body}</table>{tail}"


def _filter_notes(mode: str | None, device: str | None, tr: Any) -> tuple[str, str]:
    """The line under the title naming the filter the sessions were chosen by, and the assessments section's
    note under a mode filter ("" when there is none)."""
    parts = []
    if mode is not None:
        parts.append(tr("s_filter_mode", mode=tr.pick(MODES.get(mode), mode)))
    if device is not None:
        parts.append(tr("s_filter_device", device=device))
    if not parts:
        return "", ""
    what = ("" if tr.zh else " ").join(parts)
    line = f"<p class='meta filter' data-testid='summary-filter'>{e(tr('s_filtered', what=what))}</p>"
    note = f"<p class='meta'>{e(tr('s_filter_assess'))}</p>" if mode is not None else ""
    return line, note


def render_summary(
    *,
    patient: Any,
    plans: Sequence[Any],
    sessions_done: Mapping[int, int],
    sessions: Sequence[Mapping[str, Any]],
    events: Sequence[Mapping[str, Any]],
    scales: Sequence[Any],
    users: Mapping[int, str],
    date_from: dt.date,
    date_to: dt.date,
    lang: str = "en",
    tz: str | dt.tzinfo | None = None,
    truncated: bool = False,
    author: str | None = None,
    generated_at: dt.datetime | None = None,
    assessments: Sequence[Any] = (),
    mode: str | None = None,
    device: str | None = None,
) -> str:
    """The summary page, HTML5 (UTF-8). mode / device: the filter the sessions were chosen by (None: all), said
    under the title so that a reader knows what the totals cover. sessions: [{"session": row, "metrics":
    {...} | None}] oldest first;
    events: the safety events of those sessions (dicts with session_id, kind, message, data, user_id,
    created_at, and `at`: when it happened, the session's start plus its session time, where known); scales: the clinical scale rows assessed in the range, oldest first; plans: the patient's plans
    shown (their `sessions_done` by id); users: {id: name}; date_from / date_to: the range's local days;
    assessments: the stored robotic assessment results in the range and the last of each protocol before it
    (the baseline), any order."""
    from backend.exports import assessments as assess

    tr = _tr(lang)
    zone = _zone(tz)
    generated_at = generated_at or dt.datetime.now(dt.UTC)
    plan_by_id = {_get(p, "id"): p for p in plans}
    pid = _get(patient, "id")
    earliest = min(
        [date_from, *(_get(r, "assessed_on") for r in scales)]
    )  # a baseline score before the range
    xlim = (_day(earliest, zone) - 0.5, _day(date_to, zone) + 0.5)
    # the training outcomes over time leave the assessment sessions out: their metrics are of a protocol run
    # with the robot transparent, not of a training (their results are the assessments' section)
    training = [s for s in sessions if not assess.is_assessment(s["session"])]
    trend = _trend_svg(training, scales, plan_by_id, xlim, zone, tr)
    trend_html = (
        f"<p class='meta'>{e(tr('trend_caption'))}</p><figure>{trend}</figure>"
        if trend
        else f"<p class='absent'>{e(tr('no_trends'))}</p>"
    )
    plans_html = (
        "".join(
            f"<div class='keep'>{_plan_html(p, sessions_done.get(_get(p, 'id')), tr)}</div>" for p in plans
        )
        or f"<p class='absent'>{e(tr('no_plans'))}</p>"
    )
    period = tr("s_period", a=fmt_date(date_from, tr), b=fmt_date(date_to, tr))
    generated = tr(
        "s_generated",
        pid=pid,
        when=fmt_datetime(generated_at, tr, zone),
        who=author or "—",
        tz=_zone_name(zone, dt.datetime.combine(date_from, dt.time(12), zone)),
    )
    note = f"<p class='meta'>{e(tr('truncated', n=len(sessions)))}</p>" if truncated else ""
    filtered, assess_note = _filter_notes(mode, device, tr)
    title = f"{tr('s_title')} - {_get(patient, 'name')} - {period}"
    html_lang = "zh-CN" if tr.zh else "en"
    return f"""<!DOCTYPE html>
<html lang="{html_lang}"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{e(title)}</title>
<style>{PRINT_CSS}{SUMMARY_CSS}{assess.ASSESS_CSS}</style></head>
<body>
<p class="noprint"><button onclick="window.print()">{e(tr("print"))}</button></p>
<h1>{e(tr("s_title"))} · {e(period)}</h1>
<p class="meta">{e(generated)}</p>{filtered}
<div class="grid">
<section><h2>{e(tr("patient"))}</h2>{_kv_table(_patient_rows(patient, tr, date_to))}</section>
<section data-testid="summary-overview"><h2>{e(tr("overview"))}</h2>{
        _kv_table(_overview_rows(sessions, plans, date_from, date_to, tr))
    }</section>
</div>
<section><h2>{e(tr("plans"))}</h2><div class="grid">{plans_html}</div></section>
<section data-testid="summary-sessions"><h2>{e(tr("sessions_h"))}</h2>{note}{
        _sessions_table(sessions, plan_by_id, users, tr, zone)
    }</section>
<section><h2>{e(tr("trends"))}</h2>{trend_html}{_first_last_table(training, tr, zone)}</section>
<section data-testid="summary-scales"><h2>{e(tr("scales_h"))}</h2>{_scales_html(scales, users, tr)}</section>
<section data-testid="summary-assessments"><h2>{e(assess.STRINGS[tr.lang]["over_time"])}</h2>{assess_note}{
        assess.history_html(assessments, tr, zone, before=date_from)
    }</section>
<section class="keep" data-testid="summary-safety"><h2>{e(tr("safety_h"))}</h2>{
        _safety_html(events, users, tr, zone)
    }</section>
<section class="sign"><h2>{e(tr("comment"))}</h2>
<div class="line"></div><div class="line"></div>
<div class="signrow"><div>{e(tr("signature"))}</div><div>{e(tr("sign_date"))}</div></div>
<div class="signrow"><div>{e(tr("physician"))}</div><div>{e(tr("sign_date"))}</div></div></section>
</body></html>
"""
