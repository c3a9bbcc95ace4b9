/**
 * English and Simplified Chinese, switchable at run time, and the way clinicians write dates, numbers and units.
 *
 * - Dates: "12 Mar 2024" (day month year, never the ambiguous 03/12) in English; "2024-03-12" in Chinese
 *   (GB/T 7408, as Chinese clinical records write them). 24-hour clock in both.
 * - Numbers carry their unit after a thin space ("72.5 kg", "310 mm", "15.2°").
 * - API errors become plain sentences (`describeError`), 422 issues per field (`describeIssue`).
 *
 * Imports only the store and the API types.
 */
import { createStore, useStore } from "./store";
import type { ApiError, ValidationIssue } from "./api";

export type Lang = "en" | "zh";

const en = {
  app_name: "ExoRehab",
  app_tagline: "Upper-limb exoskeleton rehabilitation",
  skip_to_content: "Skip to content",
  language: "Language",
  lang_en: "English",
  lang_zh: "中文",
  sign_in: "Sign in",
  sign_out: "Sign out",
  signed_in_as: "Signed in as {name}",
  username: "Username",
  password: "Password",
  signing_in: "Signing in…",
  demo_login_hint: "A fresh installation prints its demo login when it starts (`exo demo`).",
  wrong_login: "Wrong username or password.",
  locked_login: "Too many failed attempts: this account is locked for a while. {detail}",
  session_expired: "Your sign-in has expired. Please sign in again.",
  nav_patients: "Patients",
  nav_main: "Main",
  patients: "Patients",
  search_patients: "Search by name or record number",
  search: "Search",
  new_patient: "New patient",
  no_patients: "No patients yet. Add the first one with “New patient”.",
  no_match: "No patient matches “{q}”.",
  n_patients: "{n} patients",
  showing: "Showing {from}–{to} of {total}",
  previous: "Previous",
  next: "Next",
  loading: "Loading…",
  saving: "Saving…",
  save: "Save",
  saved: "Saved.",
  cancel: "Cancel",
  edit: "Edit",
  delete: "Delete",
  archive: "Archive",
  archived: "Archived",
  confirm_archive: "Archive the record of {name}? Archived records are kept but hidden from the list.",
  unsaved_leave: "You have unsaved changes. Leave this page and lose them?",
  back_to_list: "All patients",
  open: "Open",
  required: "required",
  optional: "optional",
  valid_range: "valid {range}",
  exo_range: "exoskeleton adjusts {range}",
  // patient fields
  f_name: "Name",
  f_record_number: "Record number",
  f_birth_date: "Date of birth",
  f_age: "Age",
  f_sex: "Sex",
  f_affected_side: "Affected side",
  f_diagnosis: "Diagnosis",
  f_body_mass_kg: "Body mass",
  f_upper_arm_length_mm: "Upper-arm length",
  f_forearm_length_mm: "Forearm length",
  f_shoulder_width_mm: "Shoulder width (exo L1)",
  f_chest_depth_mm: "Chest depth",
  f_notes: "Notes",
  f_updated_at: "Last changed",
  f_created_at: "Created",
  sex_female: "Female",
  sex_male: "Male",
  sex_other: "Other",
  sex_unknown: "Unknown",
  side_left: "Left",
  side_right: "Right",
  side_both: "Both",
  not_set: "—",
  choose: "Choose…",
  years: "{n} y",
  record: "Record",
  identity: "Identity",
  measurements: "Exoskeleton sizing",
  clinical: "Clinical",
  // patient tabs
  tab_record: "Record",
  tab_plans: "Training plans",
  tab_sessions: "Sessions",
  tab_progress: "Progress",
  // plans
  plans: "Training plans",
  new_plan: "New plan",
  no_plans: "No training plan yet.",
  plan: "Plan",
  f_device: "Device",
  f_mode: "Mode",
  f_controller: "Controller",
  f_sessions_prescribed: "Sessions prescribed",
  f_trajectory: "Trajectory",
  f_trajectory_kind: "Path",
  f_params: "Gains",
  device_pam3: "PAM 3-DOF (pneumatic)",
  device_motor5: "Motor 5-DOF",
  device_motor3: "Motor 3-DOF (wrist locked)",
  mode_passive: "Passive",
  mode_active: "Active",
  mode_resistance: "Resistance",
  mode_passive_help: "The robot carries the arm along the path.",
  mode_active_help: "The patient moves; the robot follows and guides back to the path.",
  mode_resistance_help: "The patient works against a set load.",
  controller_default: "Default for the mode",
  controller_pid: "PID",
  controller_dim_ap: "DIM+AP (hysteresis compensation)",
  controller_mfasmc: "MFASMC",
  start_session_from_plan: "Start a session with this plan",
  plan_saved: "Plan saved.",
  // sessions
  sessions: "Sessions",
  new_session: "New session",
  no_sessions: "No session yet.",
  session: "Session",
  session_n: "Session {id}",
  f_state: "State",
  f_started_at: "Started",
  f_duration: "Duration",
  virtual_patient: "Virtual patient (simulation)",
  vp_profile: "Profile",
  vp_strength: "Strength",
  vp_none: "None: I play the patient (keyboard or 3D drag)",
  create_and_open: "Create and open the live page",
  state_created: "Ready",
  state_running: "Running",
  state_paused: "Paused",
  state_stopped: "Stopped",
  state_estopped: "Emergency-stopped",
  state_faulted: "Faulted",
  state_interrupted: "Interrupted",
  state_cancelled: "Cancelled",
  live: "Live",
  review: "Review",
  report: "Printable report",
  // metrics
  m_rmse_deg: "Joint RMSE",
  m_max_abs_error_deg: "Max joint error",
  m_path_rmse_m: "Path RMSE",
  m_max_path_deviation_m: "Max path deviation",
  m_progress_m: "Progress along path",
  m_balls_touched: "Balls touched",
  m_balls_missed: "Balls missed",
  m_mean_time_to_target_s: "Mean time per ball",
  m_sparc: "SPARC (smoothness)",
  m_ldlj: "LDLJ (jerk)",
  m_speed_peaks: "Speed peaks",
  m_path_length_ratio: "Path length ratio",
  m_patient_work_share: "Patient share of work",
  m_duration_s: "Duration",
  m_realtime_factor: "Real-time factor",
  m_safety_events: "Safety events",
  m_rom_deg: "Range of motion",
  metrics: "Outcome metrics",
  no_metrics: "Metrics appear when the session has ended.",
  // live page
  live_session: "Live session",
  estop: "EMERGENCY STOP",
  estop_hint: "Key: Esc or Space",
  estop_sent: "Emergency stop sent, waiting for the server…",
  estop_unconfirmed: "Emergency stop NOT confirmed: the server has not answered. Use the device's own stop button now. This page keeps sending the stop.",
  estop_confirmed: "Emergency stop confirmed ({ms} ms).",
  estop_server_latency: "Safe command on the arm {ms} ms after the server received it.",
  estop_already_ended: "The session had already ended: {state}.",
  estop_nothing_moving: "Nothing is moving: the session has not started. Start stays available.",
  estop_queued: "Emergency stop: the session is starting; it will be stopped the moment it runs.",
  estop_failed: "The emergency stop did not reach the server. Use the device's own stop button.",
  gain_not_applied: "Not applied (still {live}): {why}",
  view3d_hide: "Hide 3D view",
  view3d_show: "Show 3D view",
  view3d_hidden: "The 3D view is hidden (it costs this computer much of its drawing time).",
  view3d_software: "No graphics acceleration in this browser: the 3D view is drawn at reduced resolution and rate so that the controls and plots stay responsive.",
  safety_paused_request: "Paused",
  date_reads: "Reads as {date}",
  exo_range_outside: "{value} is outside what the exoskeleton adjusts to ({range}): check the fitting.",
  start: "Start",
  pause: "Pause",
  resume: "Resume",
  stop: "Stop",
  confirm_stop: "End this session? It cannot be resumed afterwards.",
  view3d: "3D view",
  view3d_unavailable: "The 3D view is not running (viewer port {port}).",
  view3d_legend: "path · ball · hand and its trail · the trunk, the affected side in red",
  view3d_drag: "Drag the arrows at the hand to push it as the patient would.",
  controls: "Controls",
  gains: "Gains",
  apply: "Apply",
  applying: "Applying…",
  reset: "Reset",
  applied: "Applied.",
  range_hint: "{min} to {max}",
  joint_angles: "Joint angles vs reference",
  joint_angles_only: "Joint angles",
  interaction_torque: "Interaction torque τh (raw and filtered)",
  command: "Command (asked and applied)",
  hud_score: "Score",
  hud_touched: "Balls touched",
  hud_time_ball: "Time on this ball",
  hud_mean_time: "Mean time per ball",
  hud_missed: "Missed",
  hand_force: "Hand force (you play the patient)",
  hand_force_keys: "Arrow keys: forward/back and left/right · Page Up/Page Down: up/down · hold Shift for more force",
  hand_force_now: "Force now: {f}",
  hand_force_off: "Keyboard hand force is off while a virtual patient is driving.",
  hand_force_focus: "Click here or press H to give the keyboard to the hand force",
  keyboard: "Keyboard",
  shortcuts: "Keyboard shortcuts",
  sc_estop: "Emergency stop",
  sc_start_pause: "Start / pause / resume",
  sc_hand: "Move the hand (simulation)",
  sc_buttons: "Move between controls / press a button (Space is the emergency stop here)",
  safety_what_ok: "none",
  safety_what_estop: "emergency stop",
  safety_what_deviation: "the hand left the path too far",
  safety_what_nan: "invalid numbers in the control loop",
  safety_what_range: "joint at the end of its range",
  safety_what_speed: "joint too fast",
  safety_what_interaction: "the patient pushed harder than the device is rated for",
  safety_what_watchdog: "no contact with the controlling screen (watchdog)",
  safety_what_saturation: "actuator at its limit",
  safety_what_limiting: "a guard is limiting the command",
  safety_what_fault: "fault",
  safety_what_stopped: "stopped by the supervisor",
  safety_what_paused: "paused by the supervisor",
  stream_connecting: "Connecting to the session…",
  stream_connected: "Live",
  stream_lost: "Connection to the session lost; reconnecting…",
  stream_closed: "The session stream has closed.",
  conn_live: "Live · newest data {age} s old",
  conn_late: "Data late · newest {age} s old",
  conn_lost: "Connection lost · newest data {age} s old",
  conn_lost_never: "Connection lost · no data received",
  conn_reconnecting: "reconnecting…",
  conn_ended: "Session ended · final state shown",
  conn_not_started: "Not started · no live data yet",
  conn_last_known: "last known",
  conn_lost_title: "CONNECTION LOST: this page no longer sees the session. What it shows is not live.",
  conn_lost_why: "No data for more than {s} s. Every control but EMERGENCY STOP is disabled until the connection is back. If the arm must stop now, use the device's own stop button.",
  conn_lost_watchdog: "Without contact, the server pauses the session after {s} s.",
  game_view: "Game view",
  game_2d: "2D",
  game_3d: "3D",
  game_2d_auto: "No graphics acceleration in this browser: the game is drawn in 2D so that the controls and plots stay responsive.",
  game_front: "Front (as the patient sees it)",
  game_side: "Side",
  game_2d_legend: "path · ball (dashed: touch radius) · hand and its trail",
  display_open: "Patient display",
  display_title: "Screen for the patient",
  display_help: "Open this link on a second monitor, a TV or a tablet: it shows the game of this session only, without controls, and stops working when the session ends.",
  display_lang: "Language of the display",
  display_copy: "Copy link",
  display_copied: "Copied.",
  display_open_window: "Open in a new window",
  display_expires: "Works until the session ends, at the latest {time}.",
  display_reach_hint: "The tablet must reach this server at {origin}.",
  display_qr: "QR code of the display link",
  display_close: "Close",
  pd_front: "Front",
  pd_reach: "Reach for the ball",
  pd_well_done: "Well done!",
  pd_get_ready: "Get ready: the exercise starts soon",
  pd_rest: "A short rest",
  pd_finished: "Finished. Great work today!",
  pd_link_ended: "This display link no longer works: the session has ended or the link has expired.",
  pd_link_unknown: "This display link is not valid.",
  pd_connecting: "Connecting…",
  pd_reconnecting: "Connection lost, reconnecting…",
  end_reason_label: "Why it ended",
  end_completed: "completed as planned",
  end_stopped: "stopped by the therapist",
  end_safety_stop: "stopped by a safety guard",
  end_estop: "emergency stop",
  end_fault: "fault",
  end_interrupted: "interrupted (the server or its session process stopped)",
  end_cancelled: "cancelled before it started",
  safety_ok: "Safety: all clear",
  safety_fired: "Safety stop: {what}",
  safety_acting: "Safety: {what}",
  safety_why: "Why: {why}",
  safety_reset_hint: "The safe state lasts until the session is resumed or stopped.",
  fault: "Fault",
  elapsed: "Elapsed",
  t_s: "Time (s)",
  deg: "deg",
  joint_n: "Joint {n}",
  ref_n: "{joint}, reference",
  raw_n: "{joint}, raw",
  filt_n: "{joint}, filtered",
  cmd_n: "{joint}, asked",
  applied_n: "{joint}, applied",
  go_review: "Open the review",
  // review
  session_review: "Session review",
  joint_tracking: "Joint tracking",
  hand_path: "Hand path vs reference path",
  hand_path_xy: "Top view (x–y)",
  hand_path_xz: "Side view (x–z)",
  events: "Events",
  no_events: "No events.",
  downloads: "Downloads",
  download_csv: "Samples (CSV)",
  download_json: "Samples (JSON)",
  download_fhir: "FHIR R4 bundle",
  download_events: "Events (JSON)",
  settings: "Settings",
  commands: "Commands",
  tau_h: "Interaction torque τh",
  no_samples: "No samples were recorded.",
  // progress
  progress: "Progress across sessions",
  no_progress: "Progress appears after the first finished session.",
  pg_mode: "Mode",
  pg_device: "Device",
  pg_all: "all",
  pg_minutes: "Running time per session (min)",
  pg_reps: "Repetitions touched per session",
  pg_weekly: "Sessions per week",
  pg_target: "plan's target",
  pg_date: "Date",
  pg_none_filtered: "No finished session in this mode and on this device.",
  pg_robot: "The robot's measures, by date",
  pg_clinical: "Clinical scales, by date",
  pg_summary: "Printable summary",
  pg_summary_hint: "For the physician or the insurer: the sessions in the range with their dose, the outcomes over time, the clinical scales and the safety events.",
  pg_from: "From",
  pg_to: "To",
  pg_open_summary: "Open the summary",
  pg_open_summary_other: "中文版",
  // clinical scales
  tab_scales: "Clinical scales",
  sc_intro: "Fugl-Meyer upper extremity (FMA-UE, 0–66 points), Action Research Arm Test (ARAT, 0–57 points) and the Modified Ashworth Scale per joint (0, 1, 1+, 2, 3, 4), each with the day it was assessed.",
  sc_record: "Record a score",
  sc_scale: "Scale",
  sc_fma_ue: "FMA-UE (Fugl-Meyer, upper extremity)",
  sc_arat: "ARAT (Action Research Arm Test)",
  sc_mas: "MAS (Modified Ashworth)",
  sc_value: "Score",
  sc_points: "points, {min}–{max}; higher is better",
  sc_grade_hint: "lower is better",
  sc_joint: "Joint (muscle group)",
  sc_date: "Assessed on",
  sc_note: "Note",
  sc_by: "Recorded by",
  sc_save: "Record",
  sc_saved: "Recorded.",
  sc_none: "No clinical scale recorded yet.",
  sc_correct: "Correct",
  sc_withdraw: "Withdraw",
  sc_reason: "Reason for the correction",
  sc_withdraw_reason: "Why is this score withdrawn (entered in error)? It stays on record, hidden from the list.",
  sc_corrected: "corrected",
  sc_withdrawn: "Withdrawn.",
  sc_need_value: "Enter the score.",
  sc_range: "A whole number from {min} to {max}.",
  sc_need_grade: "Choose a grade.",
  sc_need_joint: "Choose the joint the grade was rated for.",
  sc_future: "The date cannot be in the future.",
  sc_need_date: "Enter the date (YYYY-MM-DD).",
  sc_need_reason: "Say why the score is corrected.",
  mj_shoulder: "shoulder",
  mj_elbow: "elbow",
  mj_wrist: "wrist",
  mj_fingers: "fingers",
  mj_shoulder_adductors: "shoulder adductors",
  mj_shoulder_internal_rotators: "shoulder internal rotators",
  mj_elbow_flexors: "elbow flexors",
  mj_elbow_extensors: "elbow extensors",
  mj_forearm_pronators: "forearm pronators",
  mj_wrist_flexors: "wrist flexors",
  mj_wrist_extensors: "wrist extensors",
  mj_finger_flexors: "finger flexors",
  // errors
  e_network: "Cannot reach the ExoRehab server. Check that it is running and the network is up.",
  e_unauthorized: "Your sign-in has expired. Please sign in again.",
  e_forbidden: "Your account is not allowed to do this.",
  e_not_found: "Not found: it may have been archived, or belong to another therapist.",
  e_conflict: "Not possible right now: {detail}",
  e_validation: "Please correct the fields marked below.",
  e_rate_limited: "Too many attempts. Wait a moment and try again. {detail}",
  e_server: "The server had a problem ({status}). Your change was not saved; try again.",
  e_other: "The request failed ({status}). {detail}",
  e_field_unknown: "{field}: {msg}",
  // validation issues
  v_missing: "Required.",
  v_ge: "Must be at least {v}.",
  v_gt: "Must be more than {v}.",
  v_le: "Must be at most {v}.",
  v_lt: "Must be less than {v}.",
  v_empty: "Must not be empty.",
  v_too_long: "At most {v} characters.",
  v_number: "Must be a number.",
  v_integer: "Must be a whole number.",
  v_date: "Not a valid date (use the date picker).",
  v_future: "Cannot be in the future.",
  v_choice: "Must be one of: {v}.",
  v_extra: "Not a field the server knows.",
  v_unique: "Already used by another record.",
  v_out_of_range: "Outside {range}.",
  page_not_found: "This page does not exist.",
  // plans, the dose and why a session ended (pages/PlansTab, SessionsTab, SessionReview; sessionText.ts)
  plan_n: "Plan {n}",
  f_minutes_per_session: "Minutes per session",
  f_target_repetitions: "Target repetitions (balls)",
  f_sessions_per_week: "Sessions per week",
  f_dose: "Dose",
  f_sessions_done: "Sessions done",
  sessions_done_of: "{done} of {n}",
  per_session_min: "{m} min per session",
  per_week_n: "{n} sessions a week",
  target_balls_n: "{n} balls per session",
  until_stopped: "until stopped",
  plan_mode_on: "{mode} on the {device}",
  plan_gains_default: "the mode's defaults for the device",
  start_plan_length: "Length of this session (min)",
  start_plan_length_hint: "the plan's {m} min unless changed here",
  start_plan_length_none: "the plan sets no length: empty runs until stopped",
  f_plan: "Plan",
  no_plan: "No plan",
  cancel_session: "Cancel",
  cancel_session_title: "Cancel session {id} (it never started)",
  confirm_cancel_session: "Cancel session {id}? It never started; it stays on record as cancelled.",
  who_you: "you",
  who_user: "user {id}",
  er_completed_min: "Completed: the planned {m} min were reached",
  er_completed: "Completed",
  er_stopped_by: "Stopped by {who}",
  er_stopped: "Stopped",
  er_stopped_early: "{text} after {ran} of the planned {m} min",
  er_safety: "Stopped by the safety supervisor: {what}",
  er_deviation: "the hand left the path by {d} mm",
  er_deviation_limit: "the hand left the path by {d} mm (limit {lim} mm)",
  er_range: "the {joint} left its range of motion",
  er_range_v: "the {joint} left its range of motion ({v}°)",
  er_overspeed: "the {joint} moved too fast",
  er_overspeed_v: "the {joint} moved too fast ({v}°/s)",
  er_interaction: "the patient's torque at the {joint} was {v} N·m, over the device's rated {lim} N·m",
  er_estop: "Emergency stop",
  er_estop_by: "Emergency stop by {who}",
  er_src_stream: "from the live page",
  er_src_rest: "from the app",
  er_src_device: "at the device",
  er_fault: "Fault: {cause}",
  er_interrupted: "Interrupted: {cause}",
  er_cancelled: "Cancelled before it started",
  er_cancelled_by: "Cancelled before it started by {who}",
  dose_title: "Dose given",
  dose_running: "Running time",
  dose_running_mode: "{mode}: {t}",
  dose_gain: "Gain",
  dose_mean: "Time-weighted mean",
  dose_min_max: "Min–max",
  dose_balls: "Balls",
  dose_balls_target: "{touched} touched, {missed} missed · target {target}",
  dose_balls_plain: "{touched} touched, {missed} missed",
  dose_patient_work: "Patient's work",
  dose_robot_work: "Robot's work",
  dose_changes: "Settings changed",
  dose_pending: "The dose is on record once the session has ended and its log is complete.",
  who_adaptation: "assist-as-needed",
  change_by: "{what} (by {who})",
  change_mode: "mode → {mode}",
  go_home: "Go to the patient list",
  // settings in clinical terms (clinical.ts)
  settings_title: "Settings",
  guidance: "Guidance to the path",
  guidance_help: "how strongly the robot pulls the hand back to the path",
  guidance_none: "None",
  guidance_low: "Low",
  guidance_medium: "Medium",
  guidance_high: "High",
  guidance_custom: "Set by hand",
  guidance_sets: "K₁ {k1} N/m · K₂ {k2} N·s/m",
  guidance_default: "The mode's default ({preset})",
  guidance_off_now: "Guidance is off (K₁ = 0): the hand is free to leave the path.",
  k1_zero_confirm: "Guidance off (K₁ = 0): nothing pulls the hand back to the path, so it is free to leave it. (The deviation stop still ends the session if it goes too far.) Apply?",
  support: "Arm-weight support",
  support_help: "the share of the patient's arm weight the robot carries",
  support_sets: "= {n} upward at the hand for this patient (100 % = {full})",
  support_sets_unknown: "the patient's arm weight is not known here: set F_g in N under Engineering",
  support_in_n: "set in N: F_g z = {n} ({pct} of the arm)",
  support_in_n_only: "set in N: F_g z = {n}",
  support_apply: "Apply",
  resistance: "Resistance",
  resistance_help: "load against the direction of progress along the path",
  aan: "Assist-as-needed",
  aan_help: "support and guidance withdraw while the patient succeeds and come back when they fail",
  aan_on: "Adapt the assistance to the patient's success",
  aan_adapt_support: "arm-weight support",
  aan_adapt_k1: "guidance (K₁)",
  aan_adapts: "Adapts",
  aan_band_lo: "Success band: low (%)",
  aan_band_hi: "Success band: high (%)",
  aan_band_help: "balls touched in time, over the last balls",
  aan_window: "Balls in the window",
  aan_support_min: "Support: lowest (%)",
  aan_support_max: "Support: highest (%)",
  aan_k1_min: "Guidance K₁: lowest (N/m)",
  aan_k1_max: "Guidance K₁: highest (N/m)",
  aan_rate: "Fastest change (points of the range per minute)",
  aan_ball_time: "Time per ball (s)",
  aan_ball_time_help: "a ball not touched in time counts as a miss; needed to measure success",
  aan_pick_one: "choose what to adapt: support, guidance or both",
  aan_summary: "Assist-as-needed: {what}; success band {lo}–{hi} % over {n} balls; {t} s per ball",
  aan_summary_support: "support {a}–{b} %",
  aan_summary_k1: "guidance K₁ {a}–{b} N/m",
  aan_live_title: "Assist-as-needed",
  aan_live_band: "band {lo}–{hi} %",
  aan_live_success: "success {r} % over the last {n} balls",
  aan_live_waiting: "waiting for {n} balls",
  aan_live_now: "now",
  engineering: "Engineering: the seeds' gains",
  engineering_plan: "Engineering: the seeds' gains (only if the settings above are not enough)",
  support_or_fg: "Arm-weight support in % and F_g in N set the same force: give one of them.",
  v_taken_record_number: "This record number is already taken by another patient's record: choose another one.",
  v_taken: "Already taken by another record.",
  fixed_for_session: "Fixed for this session",
} as const;

export type Key = keyof typeof en;

const zh: Record<Key, string> = {
  app_name: "ExoRehab",
  app_tagline: "上肢外骨骼康复训练",
  skip_to_content: "跳到正文",
  language: "语言",
  lang_en: "English",
  lang_zh: "中文",
  sign_in: "登录",
  sign_out: "退出登录",
  signed_in_as: "当前用户：{name}",
  username: "用户名",
  password: "密码",
  signing_in: "正在登录…",
  demo_login_hint: "新安装的系统启动时会打印演示账号（`exo demo`）。",
  wrong_login: "用户名或密码错误。",
  locked_login: "失败次数过多，该账号已暂时锁定。{detail}",
  session_expired: "登录已过期，请重新登录。",
  nav_patients: "患者",
  nav_main: "主导航",
  patients: "患者",
  search_patients: "按姓名或病历号搜索",
  search: "搜索",
  new_patient: "新建患者",
  no_patients: "还没有患者。点击“新建患者”添加第一位。",
  no_match: "没有与“{q}”匹配的患者。",
  n_patients: "共 {n} 位患者",
  showing: "第 {from}–{to} 条，共 {total} 条",
  previous: "上一页",
  next: "下一页",
  loading: "加载中…",
  saving: "正在保存…",
  save: "保存",
  saved: "已保存。",
  cancel: "取消",
  edit: "编辑",
  delete: "删除",
  archive: "归档",
  archived: "已归档",
  confirm_archive: "归档 {name} 的病历？归档后记录保留，但不再显示在列表中。",
  unsaved_leave: "有未保存的修改。离开此页将丢失这些修改，确定吗？",
  back_to_list: "全部患者",
  open: "打开",
  required: "必填",
  optional: "选填",
  valid_range: "有效范围 {range}",
  exo_range: "外骨骼可调 {range}",
  f_name: "姓名",
  f_record_number: "病历号",
  f_birth_date: "出生日期",
  f_age: "年龄",
  f_sex: "性别",
  f_affected_side: "患侧",
  f_diagnosis: "诊断",
  f_body_mass_kg: "体重",
  f_upper_arm_length_mm: "上臂长",
  f_forearm_length_mm: "前臂长",
  f_shoulder_width_mm: "肩宽（外骨骼 L1）",
  f_chest_depth_mm: "胸厚",
  f_notes: "备注",
  f_updated_at: "最近修改",
  f_created_at: "建档时间",
  sex_female: "女",
  sex_male: "男",
  sex_other: "其他",
  sex_unknown: "未知",
  side_left: "左侧",
  side_right: "右侧",
  side_both: "双侧",
  not_set: "—",
  choose: "请选择…",
  years: "{n} 岁",
  record: "病历",
  identity: "基本信息",
  measurements: "外骨骼适配尺寸",
  clinical: "临床信息",
  tab_record: "病历",
  tab_plans: "训练方案",
  tab_sessions: "训练记录",
  tab_progress: "康复进展",
  plans: "训练方案",
  new_plan: "新建方案",
  no_plans: "还没有训练方案。",
  plan: "方案",
  f_device: "设备",
  f_mode: "训练模式",
  f_controller: "控制器",
  f_sessions_prescribed: "处方次数",
  f_trajectory: "轨迹",
  f_trajectory_kind: "路径",
  f_params: "参数",
  device_pam3: "气动肌肉 3 自由度",
  device_motor5: "电机驱动 5 自由度",
  device_motor3: "电机驱动 3 自由度（腕部锁定）",
  mode_passive: "被动训练",
  mode_active: "主动训练",
  mode_resistance: "抗阻训练",
  mode_passive_help: "机器人带动手臂沿路径运动。",
  mode_active_help: "患者主动运动，机器人跟随并引导回路径。",
  mode_resistance_help: "患者克服设定的阻力运动。",
  controller_default: "该模式的默认控制器",
  controller_pid: "PID",
  controller_dim_ap: "DIM+AP（迟滞补偿）",
  controller_mfasmc: "MFASMC（无模型自适应滑模）",
  start_session_from_plan: "按此方案开始训练",
  plan_saved: "方案已保存。",
  sessions: "训练记录",
  new_session: "新建训练",
  no_sessions: "还没有训练记录。",
  session: "训练",
  session_n: "第 {id} 号训练",
  f_state: "状态",
  f_started_at: "开始时间",
  f_duration: "时长",
  virtual_patient: "虚拟患者（仿真）",
  vp_profile: "类型",
  vp_strength: "力量",
  vp_none: "无：由我扮演患者（键盘或三维拖动）",
  create_and_open: "创建并打开实时页面",
  state_created: "就绪",
  state_running: "进行中",
  state_paused: "已暂停",
  state_stopped: "已结束",
  state_estopped: "已急停",
  state_faulted: "故障",
  state_interrupted: "已中断",
  state_cancelled: "已取消",
  live: "实时",
  review: "回顾",
  report: "打印报告",
  m_rmse_deg: "关节均方根误差",
  m_max_abs_error_deg: "最大关节误差",
  m_path_rmse_m: "路径均方根误差",
  m_max_path_deviation_m: "最大路径偏离",
  m_progress_m: "沿路径进程",
  m_balls_touched: "触球数",
  m_balls_missed: "漏球数",
  m_mean_time_to_target_s: "平均每球用时",
  m_sparc: "SPARC（平滑度）",
  m_ldlj: "LDLJ（加加速度）",
  m_speed_peaks: "速度峰数",
  m_path_length_ratio: "路径长度比",
  m_patient_work_share: "患者做功占比",
  m_duration_s: "时长",
  m_realtime_factor: "实时倍率",
  m_safety_events: "安全事件",
  m_rom_deg: "关节活动度",
  metrics: "疗效指标",
  no_metrics: "训练结束后显示指标。",
  live_session: "实时训练",
  estop: "紧急停止",
  estop_hint: "快捷键：Esc 或空格",
  estop_sent: "已发送紧急停止，正在等待服务器确认…",
  estop_unconfirmed: "紧急停止未确认：服务器没有回应。请立即使用设备本身的急停按钮。本页面会继续发送停止指令。",
  estop_confirmed: "紧急停止已确认（{ms} ms）。",
  estop_server_latency: "服务器收到后 {ms} ms 对手臂施加了安全指令。",
  estop_already_ended: "训练此前已结束：{state}。",
  estop_nothing_moving: "训练尚未开始，设备没有运动。仍可点击“开始”。",
  estop_queued: "紧急停止：训练正在启动，一开始运行就会立即停止。",
  estop_failed: "紧急停止未能送达服务器。请使用设备本身的急停按钮。",
  gain_not_applied: "未应用（仍为 {live}）：{why}",
  view3d_hide: "隐藏三维视图",
  view3d_show: "显示三维视图",
  view3d_hidden: "三维视图已隐藏（它会占用这台电脑的大量绘图时间）。",
  view3d_software: "此浏览器没有图形加速：三维视图以较低分辨率和帧率绘制，以保证控制按钮和曲线响应及时。",
  safety_paused_request: "已暂停",
  date_reads: "即 {date}",
  exo_range_outside: "{value} 超出外骨骼的调节范围（{range}）：请检查适配。",
  start: "开始",
  pause: "暂停",
  resume: "继续",
  stop: "结束",
  confirm_stop: "结束本次训练？结束后不能继续。",
  view3d: "三维视图",
  view3d_unavailable: "三维视图未运行（端口 {port}）。",
  view3d_legend: "路径 · 球 · 手及其轨迹 · 躯干，患侧为红色",
  view3d_drag: "拖动手部的箭头，像患者一样推动手臂。",
  controls: "控制",
  gains: "参数",
  apply: "应用",
  applying: "正在应用…",
  reset: "还原",
  applied: "已应用。",
  range_hint: "{min} 至 {max}",
  joint_angles: "关节角度与参考",
  joint_angles_only: "关节角度",
  interaction_torque: "交互力矩 τh（原始与滤波）",
  command: "控制指令（请求与实际）",
  hud_score: "得分",
  hud_touched: "已触球",
  hud_time_ball: "当前球用时",
  hud_mean_time: "平均每球用时",
  hud_missed: "漏球",
  hand_force: "手部力（由您扮演患者）",
  hand_force_keys: "方向键：前后、左右 · Page Up/Page Down：上下 · 按住 Shift 加大力",
  hand_force_now: "当前力：{f}",
  hand_force_off: "虚拟患者驱动时，键盘手部力不可用。",
  hand_force_focus: "点击此处或按 H，将键盘交给手部力控制",
  keyboard: "键盘",
  shortcuts: "快捷键",
  sc_estop: "紧急停止",
  sc_start_pause: "开始 / 暂停 / 继续",
  sc_hand: "移动手部（仿真）",
  sc_buttons: "在控件间移动 / 按下按钮（本页空格键为紧急停止）",
  safety_what_ok: "无",
  safety_what_estop: "紧急停止",
  safety_what_deviation: "手部偏离路径过远",
  safety_what_nan: "控制回路出现无效数值",
  safety_what_range: "关节到达活动范围极限",
  safety_what_speed: "关节速度过快",
  safety_what_interaction: "患者用力超过设备额定值",
  safety_what_watchdog: "与控制界面失去联系（看门狗）",
  safety_what_saturation: "执行器达到极限",
  safety_what_limiting: "安全保护正在限制指令",
  safety_what_fault: "故障",
  safety_what_stopped: "被安全监控停止",
  safety_what_paused: "被安全监控暂停",
  stream_connecting: "正在连接训练…",
  stream_connected: "实时",
  stream_lost: "与训练的连接中断，正在重连…",
  stream_closed: "训练数据流已关闭。",
  conn_live: "实时 · 最新数据 {age} 秒前",
  conn_late: "数据延迟 · 最新数据 {age} 秒前",
  conn_lost: "连接中断 · 最新数据 {age} 秒前",
  conn_lost_never: "连接中断 · 未收到数据",
  conn_reconnecting: "正在重连…",
  conn_ended: "训练已结束 · 显示最终状态",
  conn_not_started: "尚未开始 · 暂无实时数据",
  conn_last_known: "最后已知",
  conn_lost_title: "连接中断：本页面已无法看到训练，所显示内容不是实时的。",
  conn_lost_why: "超过 {s} 秒没有数据。在连接恢复之前，除紧急停止外的所有控制均已禁用。如需立即停止手臂，请使用设备本身的急停按钮。",
  conn_lost_watchdog: "失去联系 {s} 秒后，服务器会暂停训练。",
  game_view: "游戏视图",
  game_2d: "2D",
  game_3d: "3D",
  game_2d_auto: "此浏览器没有图形加速：游戏以二维方式绘制，以保证控制按钮和曲线响应及时。",
  game_front: "正面（患者视角）",
  game_side: "侧面",
  game_2d_legend: "路径 · 球（虚线：触球半径）· 手及其轨迹",
  display_open: "患者显示屏",
  display_title: "给患者看的屏幕",
  display_help: "在第二台显示器、电视或平板电脑上打开此链接：只显示本次训练的游戏，没有任何控制，训练结束后链接失效。",
  display_lang: "显示屏语言",
  display_copy: "复制链接",
  display_copied: "已复制。",
  display_open_window: "在新窗口中打开",
  display_expires: "在训练结束前有效，最迟至 {time}。",
  display_reach_hint: "平板电脑须能通过 {origin} 访问此服务器。",
  display_qr: "显示屏链接的二维码",
  display_close: "关闭",
  pd_front: "正面",
  pd_reach: "伸手去碰球",
  pd_well_done: "太棒了！",
  pd_get_ready: "准备好，训练马上开始",
  pd_rest: "休息一下",
  pd_finished: "训练结束，今天表现很棒！",
  pd_link_ended: "此显示链接已失效：训练已结束或链接已过期。",
  pd_link_unknown: "此显示链接无效。",
  pd_connecting: "正在连接…",
  pd_reconnecting: "连接中断，正在重连…",
  end_reason_label: "结束原因",
  end_completed: "按计划完成",
  end_stopped: "治疗师停止",
  end_safety_stop: "安全保护停止",
  end_estop: "紧急停止",
  end_fault: "故障",
  end_interrupted: "中断（服务器或训练进程停止）",
  end_cancelled: "开始前已取消",
  safety_ok: "安全：正常",
  safety_fired: "安全停止：{what}",
  safety_acting: "安全保护：{what}",
  safety_why: "原因：{why}",
  safety_reset_hint: "安全状态将保持，直到继续或结束本次训练。",
  fault: "故障",
  elapsed: "已用时",
  t_s: "时间（秒）",
  deg: "度",
  joint_n: "关节 {n}",
  ref_n: "{joint}（参考）",
  raw_n: "{joint}（原始）",
  filt_n: "{joint}（滤波）",
  cmd_n: "{joint}（请求）",
  applied_n: "{joint}（实际）",
  go_review: "打开回顾",
  session_review: "训练回顾",
  joint_tracking: "关节跟踪",
  hand_path: "手部路径与参考路径",
  hand_path_xy: "俯视（x–y）",
  hand_path_xz: "侧视（x–z）",
  events: "事件",
  no_events: "无事件。",
  downloads: "下载",
  download_csv: "采样数据（CSV）",
  download_json: "采样数据（JSON）",
  download_fhir: "FHIR R4 数据包",
  download_events: "事件（JSON）",
  settings: "设置",
  commands: "控制指令",
  tau_h: "交互力矩 τh",
  no_samples: "没有记录到采样数据。",
  progress: "历次训练进展",
  no_progress: "完成第一次训练后显示进展。",
  pg_mode: "模式",
  pg_device: "设备",
  pg_all: "全部",
  pg_minutes: "每次训练运行时间（分钟）",
  pg_reps: "每次训练触球次数",
  pg_weekly: "每周训练次数",
  pg_target: "方案目标",
  pg_date: "日期",
  pg_none_filtered: "该模式和设备下没有已完成的训练。",
  pg_robot: "机器人测量指标（按日期）",
  pg_clinical: "临床量表（按日期）",
  pg_summary: "可打印总结",
  pg_summary_hint: "供医师或保险机构使用：期间内每次训练及其剂量、疗效指标变化、临床量表和安全事件。",
  pg_from: "从",
  pg_to: "至",
  pg_open_summary: "打开总结",
  pg_open_summary_other: "English",
  tab_scales: "临床量表",
  sc_intro: "Fugl-Meyer 上肢运动评分（FMA-UE，0–66 分）、上肢动作研究测试（ARAT，0–57 分）和各关节的改良 Ashworth 量表（0、1、1+、2、3、4），并记录评定日期。",
  sc_record: "记录评分",
  sc_scale: "量表",
  sc_fma_ue: "FMA-UE（Fugl-Meyer 上肢运动评分）",
  sc_arat: "ARAT（上肢动作研究测试）",
  sc_mas: "MAS（改良 Ashworth 量表）",
  sc_value: "评分",
  sc_points: "分，{min}–{max}；分数越高越好",
  sc_grade_hint: "分级越低越好",
  sc_joint: "关节（肌群）",
  sc_date: "评定日期",
  sc_note: "备注",
  sc_by: "记录人",
  sc_save: "记录",
  sc_saved: "已记录。",
  sc_none: "尚未记录临床量表。",
  sc_correct: "更正",
  sc_withdraw: "撤回",
  sc_reason: "更正原因",
  sc_withdraw_reason: "撤回该评分的原因（录入错误）？评分仍保留在记录中，但不再显示在列表里。",
  sc_corrected: "已更正",
  sc_withdrawn: "已撤回。",
  sc_need_value: "请输入评分。",
  sc_range: "请输入 {min} 到 {max} 的整数。",
  sc_need_grade: "请选择分级。",
  sc_need_joint: "请选择评定的关节。",
  sc_future: "日期不能晚于今天。",
  sc_need_date: "请输入日期（YYYY-MM-DD）。",
  sc_need_reason: "请说明更正原因。",
  mj_shoulder: "肩",
  mj_elbow: "肘",
  mj_wrist: "腕",
  mj_fingers: "手指",
  mj_shoulder_adductors: "肩内收肌",
  mj_shoulder_internal_rotators: "肩内旋肌",
  mj_elbow_flexors: "屈肘肌",
  mj_elbow_extensors: "伸肘肌",
  mj_forearm_pronators: "前臂旋前肌",
  mj_wrist_flexors: "屈腕肌",
  mj_wrist_extensors: "伸腕肌",
  mj_finger_flexors: "屈指肌",
  e_network: "无法连接 ExoRehab 服务器。请检查服务器是否运行、网络是否正常。",
  e_unauthorized: "登录已过期，请重新登录。",
  e_forbidden: "您的账号无权执行此操作。",
  e_not_found: "未找到：可能已归档，或属于其他治疗师。",
  e_conflict: "当前无法执行：{detail}",
  e_validation: "请修改下方标出的字段。",
  e_rate_limited: "尝试次数过多，请稍后再试。{detail}",
  e_server: "服务器出错（{status}），修改未保存，请重试。",
  e_other: "请求失败（{status}）。{detail}",
  e_field_unknown: "{field}：{msg}",
  v_missing: "必填。",
  v_ge: "不能小于 {v}。",
  v_gt: "必须大于 {v}。",
  v_le: "不能大于 {v}。",
  v_lt: "必须小于 {v}。",
  v_empty: "不能为空。",
  v_too_long: "最多 {v} 个字符。",
  v_number: "必须是数字。",
  v_integer: "必须是整数。",
  v_date: "日期无效（请用日期选择器）。",
  v_future: "不能晚于今天。",
  v_choice: "必须是以下之一：{v}。",
  v_extra: "服务器不认识此字段。",
  v_unique: "已被其他记录使用。",
  v_out_of_range: "超出 {range}。",
  page_not_found: "页面不存在。",
  // 方案、训练剂量与结束原因
  plan_n: "方案 {n}",
  f_minutes_per_session: "每次训练时长（分钟）",
  f_target_repetitions: "目标次数（球数）",
  f_sessions_per_week: "每周次数",
  f_dose: "剂量",
  f_sessions_done: "已完成次数",
  sessions_done_of: "{done} / {n}",
  per_session_min: "每次 {m} 分钟",
  per_week_n: "每周 {n} 次",
  target_balls_n: "每次 {n} 个球",
  until_stopped: "直到手动结束",
  plan_mode_on: "{device}，{mode}",
  plan_gains_default: "该设备此模式的默认参数",
  start_plan_length: "本次训练时长（分钟）",
  start_plan_length_hint: "未修改时按方案的 {m} 分钟",
  start_plan_length_none: "方案未设时长：留空则直到手动结束",
  f_plan: "方案",
  no_plan: "无方案",
  cancel_session: "取消",
  cancel_session_title: "取消训练 {id}（尚未开始）",
  confirm_cancel_session: "取消训练 {id}？该训练尚未开始，将记录为已取消。",
  who_you: "您",
  who_user: "用户 {id}",
  er_completed_min: "已完成：达到计划的 {m} 分钟",
  er_completed: "已完成",
  er_stopped_by: "由 {who} 结束",
  er_stopped: "已结束",
  er_stopped_early: "{text}，运行 {ran}，计划 {m} 分钟",
  er_safety: "被安全监控停止：{what}",
  er_deviation: "手部偏离路径 {d} mm",
  er_deviation_limit: "手部偏离路径 {d} mm（限值 {lim} mm）",
  er_range: "{joint}超出活动范围",
  er_range_v: "{joint}超出活动范围（{v}°）",
  er_overspeed: "{joint}速度过快",
  er_overspeed_v: "{joint}速度过快（{v}°/s）",
  er_interaction: "{joint}处患者力矩 {v} N·m，超过设备额定值 {lim} N·m",
  er_estop: "紧急停止",
  er_estop_by: "紧急停止：由 {who}触发",
  er_src_stream: "在实时页面",
  er_src_rest: "在应用中",
  er_src_device: "在设备上",
  er_fault: "故障：{cause}",
  er_interrupted: "已中断：{cause}",
  er_cancelled: "未开始即取消",
  er_cancelled_by: "未开始即取消（{who}）",
  dose_title: "训练剂量",
  dose_running: "运行时间",
  dose_running_mode: "{mode}：{t}",
  dose_gain: "参数",
  dose_mean: "时间加权平均",
  dose_min_max: "最小–最大",
  dose_balls: "球",
  dose_balls_target: "触到 {touched} 个，漏掉 {missed} 个 · 目标 {target} 个",
  dose_balls_plain: "触到 {touched} 个，漏掉 {missed} 个",
  dose_patient_work: "患者做功",
  dose_robot_work: "机器人做功",
  dose_changes: "设置修改次数",
  dose_pending: "训练结束且记录完整后才会记录剂量。",
  who_adaptation: "按需辅助",
  change_by: "{what}（{who}）",
  change_mode: "模式 → {mode}",
  go_home: "返回患者列表",
  settings_title: "训练设置",
  guidance: "路径引导",
  guidance_help: "机器人将手拉回路径的力度",
  guidance_none: "无",
  guidance_low: "低",
  guidance_medium: "中",
  guidance_high: "高",
  guidance_custom: "手动设定",
  guidance_sets: "K₁ {k1} N/m · K₂ {k2} N·s/m",
  guidance_default: "本模式默认（{preset}）",
  guidance_off_now: "引导已关闭（K₁ = 0）：手可以自由离开路径。",
  k1_zero_confirm: "关闭引导（K₁ = 0）：没有力将手拉回路径，手可以自由离开路径。（偏离过大时，偏离停止仍会结束训练。）确定应用？",
  support: "手臂重量支撑",
  support_help: "机器人承担的患者手臂重量比例",
  support_sets: "= 该患者手部向上 {n}（100 % = {full}）",
  support_sets_unknown: "此处不知道患者的手臂重量：请在“工程参数”中以 N 设定 F_g",
  support_in_n: "以 N 设定：F_g z = {n}（手臂的 {pct}）",
  support_in_n_only: "以 N 设定：F_g z = {n}",
  support_apply: "应用",
  resistance: "阻力",
  resistance_help: "沿路径与运动方向相反的负载",
  aan: "按需辅助",
  aan_help: "患者成功时逐步减少支撑和引导，失败时再增加",
  aan_on: "根据患者的成功率调整辅助",
  aan_adapt_support: "手臂重量支撑",
  aan_adapt_k1: "引导（K₁）",
  aan_adapts: "调整",
  aan_band_lo: "成功率区间：下限（%）",
  aan_band_hi: "成功率区间：上限（%）",
  aan_band_help: "最近若干个球中按时触到的比例",
  aan_window: "统计的球数",
  aan_support_min: "支撑：最低（%）",
  aan_support_max: "支撑：最高（%）",
  aan_k1_min: "引导 K₁：最低（N/m）",
  aan_k1_max: "引导 K₁：最高（N/m）",
  aan_rate: "最快变化（每分钟占范围的百分点）",
  aan_ball_time: "每个球的时限（秒）",
  aan_ball_time_help: "超时未触到的球记为未完成；用于计算成功率",
  aan_pick_one: "请选择要调整的项目：支撑、引导或两者",
  aan_summary: "按需辅助：{what}；成功率区间 {lo}–{hi} %（最近 {n} 个球）；每球 {t} 秒",
  aan_summary_support: "支撑 {a}–{b} %",
  aan_summary_k1: "引导 K₁ {a}–{b} N/m",
  aan_live_title: "按需辅助",
  aan_live_band: "区间 {lo}–{hi} %",
  aan_live_success: "最近 {n} 个球成功率 {r} %",
  aan_live_waiting: "等待 {n} 个球",
  aan_live_now: "当前",
  engineering: "工程参数：论文中的增益",
  engineering_plan: "工程参数：论文中的增益（仅在上方设置不够时使用）",
  support_or_fg: "手臂重量支撑（%）与 F_g（N）设定的是同一个力：只填其中一个。",
  v_taken_record_number: "该病历号已被另一位患者的档案使用，请换一个。",
  v_taken: "已被另一条记录使用。",
  fixed_for_session: "本次训练固定",
};

const dictionaries: Record<Lang, Record<Key, string>> = { en, zh };

function initialLang(): Lang {
  try {
    const saved = localStorage.getItem("exo.lang");
    if (saved === "en" || saved === "zh") return saved;
  } catch {
    /* storage disabled */
  }
  const nav = typeof navigator !== "undefined" ? navigator.language : "en";
  return nav.toLowerCase().startsWith("zh") ? "zh" : "en";
}

export const lang = createStore<Lang>(initialLang());

export function setLang(l: Lang): void {
  lang.set(l);
  try {
    localStorage.setItem("exo.lang", l);
  } catch {
    /* storage disabled */
  }
  if (typeof document !== "undefined") document.documentElement.lang = l === "zh" ? "zh-CN" : "en";
}

/** Translate `key` in the current language, filling {placeholders}. */
export function t(key: Key, vars?: Record<string, string | number>, l: Lang = lang.get()): string {
  let s: string = dictionaries[l][key] ?? en[key] ?? key;
  if (vars) s = s.replace(/\{(\w+)\}/g, (m, k: string) => (k in vars ? String(vars[k]) : m));
  return s;
}

/** Re-renders the component when the language changes; returns `t`. */
export function useT(): typeof t {
  useStore(lang);
  return t;
}

export function hasKey(k: string): k is Key {
  return k in en;
}

// ---- formatting ----

/** "12 Mar 2024" / "2024-03-12". Accepts "YYYY-MM-DD" (taken as a calendar date, no time zone) or ISO date-time. */
export function formatDate(v: string | Date | null | undefined, l: Lang = lang.get()): string {
  if (!v) return t("not_set", undefined, l);
  let d: Date;
  if (typeof v === "string" && /^\d{4}-\d{2}-\d{2}$/.test(v)) {
    const [y, m, day] = v.split("-").map(Number);
    d = new Date(Date.UTC(y, m - 1, day));
    return fmtYMD(d, l, "UTC");
  }
  d = typeof v === "string" ? parseServerTime(v) : v;
  if (isNaN(d.getTime())) return String(v);
  return fmtYMD(d, l);
}

function fmtYMD(d: Date, l: Lang, timeZone?: string): string {
  if (l === "zh") {
    const p = new Intl.DateTimeFormat("en-CA", { year: "numeric", month: "2-digit", day: "2-digit", timeZone }).format(d);
    return p; // en-CA gives YYYY-MM-DD
  }
  return new Intl.DateTimeFormat("en-GB", { day: "numeric", month: "short", year: "numeric", timeZone }).format(d);
}

/** Server timestamps are UTC; some arrive without an offset: read those as UTC, not local time. */
export function parseServerTime(s: string): Date {
  const hasZone = /[zZ]|[+-]\d{2}:?\d{2}$/.test(s);
  return new Date(hasZone || !s.includes("T") ? s : s + "Z");
}

/** "12 Mar 2024, 14:05" / "2024-03-12 14:05" in the browser's time zone. */
export function formatDateTime(v: string | Date | null | undefined, l: Lang = lang.get()): string {
  if (!v) return t("not_set", undefined, l);
  const d = typeof v === "string" ? parseServerTime(v) : v;
  if (isNaN(d.getTime())) return String(v);
  const hm = new Intl.DateTimeFormat("en-GB", { hour: "2-digit", minute: "2-digit", hour12: false }).format(d);
  return l === "zh" ? `${fmtYMD(d, l)} ${hm}` : `${fmtYMD(d, l)}, ${hm}`;
}

/** Whole years between a birth date ("YYYY-MM-DD") and `today`. */
export function ageYears(birth: string | null | undefined, today: Date = new Date()): number | null {
  if (!birth || !/^\d{4}-\d{2}-\d{2}/.test(birth)) return null;
  const [y, m, d] = birth.slice(0, 10).split("-").map(Number);
  let age = today.getFullYear() - y;
  if (today.getMonth() + 1 < m || (today.getMonth() + 1 === m && today.getDate() < d)) age--;
  return age >= 0 ? age : null;
}

const THIN = "\u2009";

/** A number with its unit: formatNumber(72.456, "kg", 1) -> "72.5 kg"; degrees as "15.2°". */
export function formatQuantity(v: number | null | undefined, unit: string, digits = 1, l: Lang = lang.get()): string {
  if (v === null || v === undefined || !Number.isFinite(v)) return t("not_set", undefined, l);
  const n = formatNumber(v, digits);
  if (unit === "°" || unit === "deg") return `${n}°`;
  if (unit === "%") return `${n}${THIN}%`;
  return unit ? `${n}${THIN}${unit}` : n;
}

export function formatNumber(v: number, digits = 1): string {
  if (!Number.isFinite(v)) return String(v);
  // no thousands separators: clinicians read 1500 N, not 1,500 N; minus sign as a real minus
  const s = v.toFixed(digits);
  return s.startsWith("-") ? "\u2212" + s.slice(1) : s;
}

/** "2 min 05 s" / "2 分 05 秒" for durations. */
export function formatDuration(seconds: number | null | undefined, l: Lang = lang.get()): string {
  if (seconds === null || seconds === undefined || !Number.isFinite(seconds)) return t("not_set", undefined, l);
  const s = Math.max(0, Math.round(seconds));
  const m = Math.floor(s / 60);
  const r = s % 60;
  if (l === "zh") return m ? `${m} 分 ${String(r).padStart(2, "0")} 秒` : `${r} 秒`;
  return m ? `${m} min ${String(r).padStart(2, "0")} s` : `${r} s`;
}

/** A range as clinicians write it: "290–350 mm". */
export function formatRange(min: number | undefined, max: number | undefined, unit: string): string {
  const u = unit ? `${THIN}${unit}` : "";
  if (min !== undefined && max !== undefined) return `${trimNum(min)}–${trimNum(max)}${u}`;
  if (min !== undefined) return `≥${THIN}${trimNum(min)}${u}`;
  if (max !== undefined) return `≤${THIN}${trimNum(max)}${u}`;
  return "";
}

export function trimNum(v: number): string {
  return String(Math.round(v * 1e6) / 1e6).replace("-", "\u2212");
}

// ---- names the server sends in English ----

const JOINTS: Record<string, { en: string; zh: string }> = {
  shoulder_abduction: { en: "shoulder abduction", zh: "肩外展" },
  shoulder_flexion: { en: "shoulder flexion", zh: "肩前屈" },
  elbow_flexion: { en: "elbow flexion", zh: "肘屈曲" },
  wrist_pronation: { en: "wrist pronation", zh: "前臂旋前" },
  wrist_rotation: { en: "wrist rotation", zh: "前臂旋转" },
  wrist_flexion: { en: "wrist flexion", zh: "腕屈曲" },
};

/** A joint's name as the device names it ("elbow_flexion") in the current language. */
export function jointLabel(name: string | undefined, index: number, l: Lang = lang.get()): string {
  if (name && JOINTS[name]) return JOINTS[name][l];
  if (name) return name.replace(/_/g, " ");
  return t("joint_n", { n: index + 1 }, l);
}

const EVENT_KINDS: Record<string, { en: string; zh: string }> = {
  "state.created": { en: "created", zh: "创建" },
  "state.running": { en: "running", zh: "开始/继续" },
  "state.paused": { en: "paused", zh: "暂停" },
  "state.stopped": { en: "stopped", zh: "结束" },
  "state.estopped": { en: "emergency-stopped", zh: "急停" },
  "state.faulted": { en: "fault", zh: "故障" },
  "state.interrupted": { en: "interrupted", zh: "中断" },
  "params.changed": { en: "gains changed", zh: "参数修改" },
  "mode.changed": { en: "mode changed", zh: "模式切换" },
  "game.spawn": { en: "ball shown", zh: "出球" },
  "game.touch": { en: "ball touched", zh: "触球" },
  "game.miss": { en: "ball missed", zh: "漏球" },
  "game.complete": { en: "game complete", zh: "游戏完成" },
  "hand_force.start": { en: "hand force on", zh: "施加手部力" },
  "hand_force.end": { en: "hand force off", zh: "撤除手部力" },
  "safety.estop": { en: "emergency stop", zh: "紧急停止" },
  "safety.estop_applied": { en: "safe command applied", zh: "已施加安全指令" },
  "safety.deviation_warning": { en: "path deviation warning", zh: "路径偏离警告" },
  "safety.deviation_stop": { en: "path deviation stop", zh: "路径偏离停止" },
  "safety.watchdog": { en: "watchdog", zh: "看门狗" },
  "safety.speed_limit": { en: "speed limited", zh: "限速" },
  "safety.joint_limit": { en: "joint at its limit", zh: "关节到达极限" },
  "safety.nan": { en: "invalid numbers", zh: "无效数值" },
  "safety.nonfinite": { en: "invalid numbers", zh: "无效数值" },
  "safety.saturation": { en: "actuator at its limit", zh: "执行器达到极限" },
  "safety.range_trip": { en: "joint out of range", zh: "关节超出范围" },
  "safety.overspeed": { en: "joint too fast", zh: "关节超速" },
  "safety.pause": { en: "paused (safe state)", zh: "暂停（安全状态）" },
  "safety.reset": { en: "safe state released", zh: "解除安全状态" },
  "safety.session_end": { en: "session ended (safe state)", zh: "训练结束（安全状态）" },
  "safety.deviation_unarmed": { en: "deviation stop not yet armed", zh: "偏离保护尚未生效" },
  "safety.interaction_limit": { en: "patient pushed harder than the device is rated for", zh: "患者用力超过设备额定值" },
  "safety.range_excursion": { en: "joint out of range after the stop", zh: "停止后关节超出范围" },
  "safety.overspeed_excursion": { en: "joint too fast after the stop", zh: "停止后关节超速" },
  "safety.plant_error": { en: "device error", zh: "设备错误" },
  "runtime.stats": { en: "loop timing", zh: "控制回路计时" },
};

/** A session event's kind ("game.touch") in words of the current language; unknown kinds as they are. */
export function eventKindLabel(kind: string, l: Lang = lang.get()): string {
  return EVENT_KINDS[kind]?.[l] ?? kind;
}

// ---- errors in words ----

/** One validation issue as a sentence, in the current language. */
export function describeIssue(issue: ValidationIssue, l: Lang = lang.get()): string {
  const c = issue.ctx ?? {};
  const tt = (k: Key, v?: Record<string, string | number>) => t(k, v, l);
  switch (issue.type) {
    case "taken":
      return tt(issue.loc[issue.loc.length - 1] === "record_number" ? "v_taken_record_number" : "v_taken");
    case "missing":
      return tt("v_missing");
    case "greater_than_equal":
      return tt("v_ge", { v: String(c.ge) });
    case "greater_than":
      return tt("v_gt", { v: String(c.gt) });
    case "less_than_equal":
      return tt("v_le", { v: String(c.le) });
    case "less_than":
      return tt("v_lt", { v: String(c.lt) });
    case "string_too_short":
      return tt("v_empty");
    case "string_too_long":
      return tt("v_too_long", { v: String(c.max_length) });
    case "float_parsing":
    case "float_type":
    case "finite_number":
      return tt("v_number");
    case "int_parsing":
    case "int_type":
    case "int_from_float":
      return tt("v_integer");
    case "date_parsing":
    case "date_from_datetime_parsing":
    case "date_type":
      return tt("v_date");
    case "date_past":
    case "date_past_or_today":
      return tt("v_future");
    case "literal_error":
    case "enum":
      return tt("v_choice", { v: String(c.expected ?? "").replace(/'/g, "") });
    case "extra_forbidden":
      return tt("v_extra");
    default: {
      // value_error & co: the server's own sentence ("Value error, birth_date is in the future")
      const msg = issue.msg.replace(/^(Value error|Assertion failed),\s*/i, "");
      return msg ? msg.charAt(0).toUpperCase() + msg.slice(1) : issue.type;
    }
  }
}

/** The error as one plain sentence for a banner next to the button or form that caused it. */
export function describeError(err: unknown, l: Lang = lang.get()): string {
  const e = err as Partial<ApiError> | null;
  if (!e || typeof e !== "object" || !("kind" in e)) {
    return err instanceof Error ? err.message : String(err);
  }
  const detail = (e as ApiError).serverText ?? "";
  switch (e.kind) {
    case "network":
      return t("e_network", undefined, l);
    case "unauthorized":
      return t("e_unauthorized", undefined, l);
    case "forbidden":
      return t("e_forbidden", undefined, l);
    case "not_found":
      return t("e_not_found", undefined, l);
    case "conflict":
      return t("e_conflict", { detail }, l);
    case "validation":
      return detail ? detail : t("e_validation", undefined, l);
    case "rate_limited":
      return t("e_rate_limited", { detail }, l);
    case "server":
      return t("e_server", { status: e.status ?? 500 }, l);
    default:
      return t("e_other", { status: e.status ?? "?", detail }, l);
  }
}
