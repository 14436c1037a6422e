// Study-style evaluation plots shared by the run page and the comparison view. Every empty or
// degenerate state is said in words instead of an empty plot.
"use strict";

const OUTCOME_STYLE = [
  ["I", "full success", "#2e9e4f"],
  ["II", "single-gripper success", "#e0b020"],
  ["III", "box drop", "#e8812b"],
  ["IV", "full failure", "#d33b3b"],
];

// The run's name from the API (policy name, execution option, run number).
function runLabel(run) {
  if (run.label) return run.label;
  return run.policy_id ? `policy ${run.policy_id} · run ${run.id}` : `${run.baseline} baseline · run ${run.id}`;
}

// Replace a plot container's content with a sentence (an empty state).
function sayInstead(el, text) {
  const node = typeof el === "string" ? document.getElementById(el) : el;
  if (window.Plotly) Plotly.purge(node);
  node.innerHTML = "";
  const p = document.createElement("p");
  p.className = "muted empty-plot";
  p.textContent = text;
  node.appendChild(p);
}

// Stacked horizontal bars (one row per run) of outcome percentages. The Wilson 95 % interval
// of the full-success rate is its own trace (a point at the rate with an x error bar), so it
// is drawn for a run with no full success too, where the green segment has no length.
function successBars(el, runs) {
  const shown = runs;
  const labels = shown.map((r) => runLabel(r) + ((r.summary.n || 0) > 0 ? "" : " (no trials finished)"));
  const traces = OUTCOME_STYLE.map(([key, name, color]) => {
    const pct = shown.map((r) => 100 * ((r.summary.counts || {})[key] || 0) / Math.max(1, r.summary.n || 0));
    return { type: "bar", orientation: "h", name: `${key} ${name}`, y: labels, x: pct,
      marker: { color }, hovertemplate: "%{x:.1f}%<extra>" + name + "</extra>" };
  });
  const w = shown.map((r) => r.summary.wilson_full_success || {});
  const full = shown.map((r) => 100 * ((r.summary.counts || {}).I || 0) / Math.max(1, r.summary.n || 0));
  traces.push({ type: "scatter", mode: "markers", name: "full success, Wilson 95%", y: labels, x: full,
    marker: { color: "#1d2330", size: 7, symbol: "line-ns-open" }, showlegend: false,
    hovertemplate: "full success %{x:.1f}%<extra>Wilson 95%</extra>",
    error_x: { type: "data", symmetric: false, color: "#1d2330", thickness: 2, width: 6,
      array: w.map((x, j) => (x.high == null ? 0 : 100 * x.high - full[j])),
      arrayminus: w.map((x, j) => (x.low == null ? 0 : full[j] - 100 * x.low)) } });
  Plotly.newPlot(el, traces, {
    barmode: "stack", height: 120 + 50 * shown.length, margin: { t: 40, r: 20, l: 260, b: 50 },
    xaxis: { range: [0, 100], title: { text: "% of trials (Wilson 95% interval on full success)" } },
    legend: { orientation: "h", y: 1.02, yanchor: "bottom", x: 0, traceorder: "normal" },
  }, { responsive: true });
}

// Knot-error histograms of the runs, on each run's stored edges (data-driven since the
// summaries carry them; older fixed 0–10 cm edges are cut to the bins that hold data).
function errorHistograms(el, runs, key, title) {
  const hists = runs.map((r) => ({ run: r, h: ((r.summary.histograms || {})[key]) || { edges: [], counts: [] } }));
  const total = hists.reduce((n, { h }) => n + h.counts.reduce((a, b) => a + b, 0) + (h.overflow || 0), 0);
  if (!total) {
    sayInstead(el, `No ${title}: no prediction was made while both grippers held the box, so there are no knot errors to plot.`);
    return;
  }
  let top = 0;
  const traces = hists.map(({ run, h }) => {
    const mids = h.counts.map((_, i) => 0.5 * (h.edges[i] + h.edges[i + 1]));
    const widths = h.counts.map((_, i) => h.edges[i + 1] - h.edges[i]);
    h.counts.forEach((c, i) => { if (c) top = Math.max(top, h.edges[i + 1]); });
    const over = h.overflow ? ` (+${h.overflow} beyond ${h.edges[h.edges.length - 1]})` : "";
    return { type: "bar", x: mids, y: h.counts, width: widths, name: runLabel(run) + over, opacity: 0.7 };
  });
  Plotly.newPlot(el, traces, {
    barmode: "overlay", height: 300, margin: { t: 30, r: 20, l: 50, b: 40 }, showlegend: true,
    legend: { orientation: "h", y: -0.3 },
    title: { text: title, font: { size: 13 } },
    xaxis: { title: { text: title }, range: top > 0 ? [0, top] : undefined },
    yaxis: { title: { text: "knot points" } },
  }, { responsive: true });
}

function fmtMeanStd(s) {
  if (!s || s.mean === null || s.mean === undefined) return "—";
  return `${s.mean.toFixed(3)} ± ${(s.std || 0).toFixed(3)}`;
}

function fmtN(x, d) { return x === null || x === undefined ? "—" : Number(x).toFixed(d); }

// Internal force of a run (N): carry mean; median / max of the per-trial peaks.
function forceCell(run) {
  const f = run.summary.force || {};
  if (!f.n_knots) return "—";
  const peaks = (f.per_trial || {}).f_max || {};
  return `${fmtN(f.f_mean, 2)}; ${fmtN(peaks.q50, 1)} / ${fmtN(f.f_max, 1)}`;
}

function errorRow(run) {
  const e = run.summary.errors || {};
  const c = run.summary.counts || {};
  const w = run.summary.wilson_full_success || {};
  return `<tr data-run-id="${run.id}"><td><a href="/evaluation/${run.id}">${escapeHtml(runLabel(run))}</a></td>
    <td>${run.summary.n ?? ""}</td><td>${c.I || 0}/${c.II || 0}/${c.III || 0}/${c.IV || 0}</td>
    <td>${run.summary.binary_success_rate != null ? (100 * run.summary.binary_success_rate).toFixed(1) + "%" : ""}</td>
    <td>${w.low != null ? `${(100 * w.low).toFixed(1)}–${(100 * w.high).toFixed(1)}%` : ""}</td>
    <td class="err-pos">${fmtMeanStd(e.pos_cm)}</td><td class="err-rot">${fmtMeanStd(e.rot_deg)}</td>
    <td class="force">${forceCell(run)}</td></tr>`;
}

// Outcome bars into `barsEl`, one error row per run into `rowsSelector`, error histograms.
function showRunPlots(runs, barsEl, rowsSelector) {
  successBars(barsEl, runs);
  document.querySelector(rowsSelector).innerHTML = runs.map(errorRow).join("");
  errorHistograms("hist-pos", runs, "pos_cm", "position error (cm)");
  errorHistograms("hist-rot", runs, "rot_deg", "orientation error (deg)");
}
