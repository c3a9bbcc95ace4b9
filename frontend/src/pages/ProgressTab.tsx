/** A patient's outcome metrics across sessions, one chart per metric (x: session number, date in the legend). */
import { useEffect, useMemo, useState } from "preact/hooks";
import type { Patient, SessionInfo } from "../api";
import { api } from "../auth";
import { ErrorBanner, Spinner } from "../components";
import { formatDate, lang, useT } from "../i18n";
import { metricView } from "../metricsView";
import { Plot, PALETTE } from "../plot";
import { chartableMetrics, progressPoints, seriesFor } from "../progress";
import { useStore } from "../store";

const CHARTS = ["path_rmse_m", "max_path_deviation_m", "balls_touched", "time_to_target_s", "sparc", "ldlj", "rmse_deg", "rom_deg", "patient_work_share_pct", "progress_m"];

export function ProgressTab({ patient }: { patient: Patient }) {
  const tt = useT();
  const l = useStore(lang);
  const [progress, setProgress] = useState<unknown>(undefined);
  const [sessions, setSessions] = useState<SessionInfo[]>([]);
  const [error, setError] = useState<unknown>(null);

  useEffect(() => {
    Promise.all([api.progress(patient.id).catch(() => null), api.listSessions(patient.id, { limit: 200 }).then((p) => p.items)])
      .then(([p, s]) => {
        setProgress(p);
        setSessions(s);
      })
      .catch(setError);
  }, [patient.id]);

  const points = useMemo(() => progressPoints(progress, sessions), [progress, sessions]);
  const keys = useMemo(() => chartableMetrics(points, CHARTS), [points]);

  if (error) return <ErrorBanner error={error} />;
  if (progress === undefined) return <Spinner />;
  if (!points.length || !keys.length) return <p class="empty">{tt("no_progress")}</p>;

  return (
    <div class="progress">
      <h2 class="sr-only">{tt("progress")}</h2>
      <ol class="progress-legend">
        {points.map((p, i) => (
          <li>
            <span class="mono">{i + 1}</span> · {formatDate(new Date(p.t))} · #{p.session_id}
          </li>
        ))}
      </ol>
      <div class="chart-grid">
        {keys.map((k, i) => {
          const v = metricView(k)!;
          const [x, y] = seriesFor(points, k);
          const label = v.label[l] + (v.unit ? ` (${v.unit})` : "") + (v.perJoint ? (l === "zh" ? "，各关节平均" : ", mean of joints") : "");
          return (
            <Plot
              key={k + l}
              title={label + (v.better ? (v.better === "higher" ? " ↑" : " ↓") : "")}
              series={[{ label: v.label[l], color: PALETTE[i % PALETTE.length], width: 2, points: true }]}
              data={[x, y] as never}
              height={180}
              xLabel={l === "zh" ? "训练序号" : "Session"}
              xIntegers
              yLabel={v.unit}
            />
          );
        })}
      </div>
    </div>
  );
}
