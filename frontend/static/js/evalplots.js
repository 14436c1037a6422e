// Study-style evaluation plots shared by the run page and the comparison view.
"use strict";

const OUTCOME_STYLE = [
  ["I", "full success", "#2e9e4f"],
  ["II", "single-gripper success", "#e0b020"],
  ["III", "box drop", "#e8812b"],
  ["IV", "full failure", "#d33b3b"],
];

function runLabel(run) {
  return run.policy_id ? `run ${run.id} · policy ${run.policy_id}` : `run ${run.id} · ${run.baseline}`;
}

// Stacked horizontal bars (one row per run) of outcome percentages, with the Wilson 95 %
// interval of the full-success rate drawn on the green segment.
function successBars(el, runs) {
  const labels = runs.map(runLabel);
  const traces = OUTCOME_STYLE.map(([key, name, color], i) => {
    const pct = runs.map((r) => 100 * ((r.summary.counts || {})[key] || 0) / Math.max(1, r.summary.n || 0));
    const trace = { type: "bar", orientation: "h", name: `${key} ${name}`, y: labels, x: pct,
      marker: { color }, hovertemplate: "%{x:.1f}%<extra>" + name + "</extra>" };
    if (i === 0) {
      const w = runs.map((r) => r.summary.wilson_full_success || {});
      trace.error_x = { type: "data", symmetric: false, color: "#1d2330", thickness: 2, width: 6,
        array: w.map((x, j) => 100 * (x.high ?? 0) - pct[j]),
        arrayminus: w.map((x, j) => pct[j] - 100 * (x.low ?? 0)) };
    }
    return trace;
  });
  Plotly.newPlot(el, traces, {
    barmode: "stack", height: 120 + 50 * runs.length, margin: { t: 40, r: 20, l: 160, b: 50 },
    xaxis: { range: [0, 100], title: { text: "% of trials (Wilson 95% interval on full success)" } },
    legend: { orientation: "h", y: 1.02, yanchor: "bottom", x: 0, traceorder: "normal" },
  }, { responsive: true });
}

function errorHistograms(el, runs, key, title) {
  const traces = runs.map((r) => {
    const h = ((r.summary.histograms || {})[key]) || { edges: [], counts: [] };
    const mids = h.counts.map((_, i) => 0.5 * (h.edges[i] + h.edges[i + 1]));
    return { type: "bar", x: mids, y: h.counts, name: runLabel(r), opacity: 0.7 };
  });
  Plotly.newPlot(el, traces, {
    barmode: "overlay", height: 300, margin: { t: 30, r: 20, l: 50, b: 40 },
    title: { text: title, font: { size: 13 } }, xaxis: { title: { text: title } },
    yaxis: { title: { text: "knot points" } },
  }, { responsive: true });
}

function fmtMeanStd(s) {
  if (!s || s.mean === null || s.mean === undefined) return "—";
  return `${s.mean.toFixed(3)} ± ${(s.std || 0).toFixed(3)}`;
}

function errorRow(run) {
  const e = run.summary.errors || {};
  const c = run.summary.counts || {};
  const w = run.summary.wilson_full_success || {};
  return `<tr data-run-id="${run.id}"><td><a href="/evaluation/${run.id}">${escapeHtml(runLabel(run))}</a></td>
    <td>${run.summary.n ?? ""}</td><td>${c.I || 0}/${c.II || 0}/${c.III || 0}/${c.IV || 0}</td>
    <td>${run.summary.binary_success_rate != null ? (100 * run.summary.binary_success_rate).toFixed(1) + "%" : ""}</td>
    <td>${w.low != null ? `${(100 * w.low).toFixed(1)}–${(100 * w.high).toFixed(1)}%` : ""}</td>
    <td class="err-pos">${fmtMeanStd(e.pos_cm)}</td><td class="err-rot">${fmtMeanStd(e.rot_deg)}</td></tr>`;
}

// Outcome bars into `barsEl`, one error row per run into `rowsSelector`, error histograms.
function showRunPlots(runs, barsEl, rowsSelector) {
  successBars(barsEl, runs);
  document.querySelector(rowsSelector).innerHTML = runs.map(errorRow).join("");
  errorHistograms("hist-pos", runs, "pos_cm", "position error (cm)");
  errorHistograms("hist-rot", runs, "rot_deg", "orientation error (deg)");
}
