// One trial's time series (GET /api/evals/{run}/trials/{index}/series): the internal force on
// the box per knot, its markers coloured by magnitude on the replay's green-to-red scale, the
// held knots shaded; and the knot / executed-command constraint errors. Used by the run page
// (a trial row's "plot") and the trial replay page (drawn at load).
"use strict";

const FORCE_SCALE_N = 20;  // red at and beyond: about the fingers' slip limit at 16 N
const FORCE_COLORS = [[0, "rgb(40,200,80)"], [1, "rgb(230,40,40)"]];

// [start, end] time spans where `held` is true, as plotly rectangles behind the traces.
function heldSpans(t, held) {
  const shapes = [];
  let start = null;
  for (let i = 0; i <= t.length; i++) {
    const on = i < t.length && held[i];
    if (on && start === null) start = i > 0 ? t[i - 1] : t[i];
    if (!on && start !== null) {
      shapes.push({ type: "rect", xref: "x", yref: "paper", x0: start, x1: t[i - 1], y0: 0, y1: 1,
        fillcolor: "rgba(47,111,223,0.08)", line: { width: 0 }, layer: "below" });
      start = null;
    }
  }
  return shapes;
}

function drawTrialForce(el, s) {
  const f = s.force || {};
  if (!f.f_max || !f.f_max.some((x) => x !== null)) {
    sayInstead(el, f.f_max ? "No internal force: the two grippers never carried the box alone in this trial."
      : "This trial's record has no internal force (recorded before the metric existed, or on the real arms, where nothing measures it).");
    return;
  }
  const traces = [
    { x: s.t, y: f.f_mean, mode: "lines", name: "|f_int| mean per knot", line: { color: "#555", width: 1.5 },
      connectgaps: false },
    { x: s.t, y: f.f_max, mode: "markers", name: "|f_int| peak per knot",
      marker: { size: 6, color: f.f_max.map((x) => x ?? 0), cmin: 0, cmax: FORCE_SCALE_N,
        colorscale: FORCE_COLORS, colorbar: { title: { text: "N" }, thickness: 10 } } },
    { x: s.t, y: f.tension_max, mode: "lines", name: "tension peak (stretch)", line: { color: "#2f6fdf", dash: "dot", width: 1 },
      visible: "legendonly" },
    { x: s.t, y: f.squeeze_max, mode: "lines", name: "squeeze peak", line: { color: "#e8812b", dash: "dot", width: 1 },
      visible: "legendonly" },
  ];
  Plotly.newPlot(el, traces, {
    title: { text: "internal force on the box (shaded: both grippers hold it)", font: { size: 13 } },
    xaxis: { title: { text: "t (s)" } }, yaxis: { title: { text: "N" }, rangemode: "tozero" },
    shapes: heldSpans(s.t, s.held), margin: { t: 40, r: 20, l: 50, b: 40 },
    legend: { orientation: "h", y: -0.25 },
  }, { responsive: true });
}

function drawTrialErrors(el, s) {
  const any = (a) => (a || []).some((x) => x !== null);
  if (!any(s.chunk_pos_cm_max) && !any(s.cmd_pos_cm)) {
    sayInstead(el, "No constraint errors: no prediction was made while both grippers held the box.");
    return;
  }
  Plotly.newPlot(el, [
    { x: s.chunk_t, y: s.chunk_pos_cm_max, mode: "markers", name: "largest knot error of the prediction (cm)",
      marker: { size: 5, color: "#2f6fdf" } },
    { x: s.t, y: s.cmd_pos_cm, mode: "lines", name: "executed-command error, max per segment (cm)",
      line: { color: "#d33b3b", width: 1.5 } },
  ], {
    title: { text: "constraint error (position)", font: { size: 13 } },
    xaxis: { title: { text: "t (s)" } }, yaxis: { title: { text: "cm" }, rangemode: "tozero" },
    shapes: heldSpans(s.t, s.held), margin: { t: 40, r: 20, l: 50, b: 40 },
    legend: { orientation: "h", y: -0.3 },
  }, { responsive: true });
}

// Fetch and draw trial `index` of run `runId` into #trial-force / #trial-errors.
async function showTrial(runId, index) {
  const s = await api("GET", `/api/evals/${runId}/trials/${index}/series`);
  for (const id of ["trial-force", "trial-errors"]) {
    const el = document.getElementById(id);
    if (el) el.hidden = false;
  }
  const title = document.getElementById("trial-title");
  if (title) title.textContent = `${index} · outcome ${s.outcome || "—"} · ended at ${s.t_end != null ? s.t_end.toFixed(1) : "—"} s (${s.reason || "no reason recorded"})`;
  const note = document.getElementById("trial-note");
  if (note) note.hidden = true;
  drawTrialForce("trial-force", s);
  if (document.getElementById("trial-errors")) drawTrialErrors("trial-errors", s);
  return s;
}

document.addEventListener("DOMContentLoaded", () => {
  const el = document.getElementById("trial-force");
  if (el && el.dataset.runId && el.dataset.index) {  // the replay page: this one trial
    showTrial(el.dataset.runId, el.dataset.index).catch((err) => sayInstead(el, `No time series: ${err.message}`));
  }
});
