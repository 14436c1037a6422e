// A hardware session's small multiples from its series (GET /api/hardware/sessions/{id}/
// series.json, worker/hardware/session_series.py): measured joints per arm, tracking error,
// joint torques, finger separations and the status cadence beside the watchdog window, on the
// replay's clock. Panels, layout and the time cursor are episode_plots.js's; the markup is
// templates/_session_plots.html.
"use strict";

const SESSION_PANELS = ["session-arm-left", "session-arm-right", "session-tracking",
  "session-torque", "session-fingers", "session-ages"];
const ARM_SIDES = [["left", "#2f6fdf"], ["right", "#e8812b"]];

// One trace per arm of the (T, 2) series `key`.
function perArm(s, key, unit, extra = {}) {
  return ARM_SIDES.map(([side, color], a) => ({
    x: s.t, y: s[key].map((row) => row[a]), name: `${side}${extra.suffix || ""}`, mode: "lines",
    line: { color, width: 1.4, dash: extra.dash || "solid" }, yaxis: extra.yaxis,
    hovertemplate: `${side} %{y:.3f} ${unit}<extra></extra>`,
  }));
}

function hasPairs(s, key) {
  return Array.isArray(s[key]) && s[key].length === s.t.length && s[key].every((r) => r.length === 2);
}

// Draws every panel, or says why it cannot (`err`: the request's failure, if any); Plotly's
// promises.
function drawSessionPlots(s, err, jobId) {
  const drawn = [];
  const box = document.getElementById("session-plot");
  const note = document.getElementById("no-session-plots");
  if (!(s && Array.isArray(s.t) && s.t.length)) {
    const why = !(err instanceof Error) ? "its series holds no samples"
      : err.status === 404 ? "no series was written for it (the worker decodes the log when the "
        + "session ends or its replay opens; a log without valid status from both arms has none)"
      : err.message;
    SESSION_PANELS.forEach(unplot);
    box.hidden = true;
    note.textContent = `No plots for hardware session #${jobId}: ${why}.`;
    note.hidden = false;
    return drawn;
  }
  box.hidden = false;
  note.hidden = true;
  const opts = { responsive: true, displaylogo: false };
  const draw = (id, traces, yaxis, extra) => {
    present(id);
    drawn.push(Plotly.react(id, traces, panelLayout(s, yaxis, extra), opts));
  };
  for (const [id, first] of [["session-arm-left", 0], ["session-arm-right", 7]]) {
    if (!Array.isArray(s.joints) || s.joints[0].length < first + 7) {
      missing(id, `Session #${jobId}'s series has no joint angles for this arm.`);
    } else {
      draw(id, joints(s, first), { title: { text: "angle (rad)" } });
    }
  }
  const panels = [
    ["session-tracking", "tracking_deg", () => [perArm(s, "tracking_deg", "°"),
      { title: { text: "deg" }, rangemode: "tozero", exponentformat: "e" }]],
    ["session-torque", "torque_nm", () => [
      [...perArm(s, "torque_nm", "N·m"),
       ...perArm(s, "ext_torque_share", "of the stop", { dash: "dot", yaxis: "y2", suffix: " ext" })],
      { title: { text: "‖τ‖ (N·m)" }, rangemode: "tozero" },
      { yaxis2: { title: { text: "|τ_ext| / stop" }, overlaying: "y", side: "right", zeroline: false,
                  showgrid: false, automargin: true, tickformat: ".0%", dtick: 0.25,
                  range: [0, Math.max(1.05, ...s.ext_torque_share.flat().map((v) => 1.05 * v))] } }]],
    ["session-fingers", "separation_mm", () => [perArm(s, "separation_mm", "mm"),
      { title: { text: "mm" }, rangemode: "tozero" }]],
    ["session-ages", "status_age_ms", () => {
      const traces = perArm(s, "status_age_ms", "ms");
      if (Number.isFinite(s.status_timeout_ms)) {
        traces.push({ x: [s.t[0], s.t[s.t.length - 1]], y: [s.status_timeout_ms, s.status_timeout_ms],
          name: "watchdog", mode: "lines", line: { color: "#d33b3b", width: 1.2, dash: "dash" },
          hovertemplate: "watchdog %{y:.0f} ms<extra></extra>" });
      }
      return [traces, { title: { text: "ms" }, rangemode: "tozero" }];
    }],
  ];
  for (const [id, key, build] of panels) {
    if (!hasPairs(s, key)) {
      missing(id, `Session #${jobId}'s series has no ${key.replace(/_/g, " ")} (written by an `
        + "older version of the worker).");
      continue;
    }
    draw(id, ...build());
  }
  return drawn;
}

// The session's series under the replay; returns moveTo(t) for the replay's time, as
// episodeSeries in replay.js does. `retry()` fetches again (the replay job writes the series of
// a session that never ended when it opens).
function sessionSeries(jobId) {
  let at = null;
  let drawn = false;
  let loading = false;
  const load = async () => {
    if (drawn || loading) return;
    loading = true;
    const s = await api("GET", `/api/hardware/sessions/${jobId}/series.json`).catch((e) => e);
    const ok = !(s instanceof Error);
    await Promise.all(drawSessionPlots(ok ? s : null, s, jobId));
    if (ok) {
      syncEpisodePlots(() => s.t, null, SESSION_PANELS, "session-plot");
      drawn = true;
      if (at !== null) moveEpisodeCursors(at, SESSION_PANELS);
    }
    loading = false;
  };
  load();
  const moveTo = (t) => {
    if (typeof t !== "number" || t === at) return;
    at = t;
    if (drawn) moveEpisodeCursors(t, SESSION_PANELS);
  };
  return { moveTo, retry: load };
}
