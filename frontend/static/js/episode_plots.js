// An episode's small-multiple plots from its summary (GET /api/episodes/{id}/summary.json,
// worker/data/stats.py episode_summary): joint angles per arm, the X_LR constraint error
// (measured and commanded), curvature, with transports shaded and a vertical time cursor.
// Shared by the dataset page's visualizer and the episode replay page; the markup is
// templates/_episode_plots.html.
"use strict";

const PANELS = ["plot-arm-left", "plot-arm-right", "plot-error", "plot-curvature"];
const ARMS = [["plot-arm-left", 0], ["plot-arm-right", 7]];  // first joint of each arm in q14
const JOINT_COLORS = ["#2f6fdf", "#e8812b", "#2e9e4f", "#d33b3b", "#6b4bd6", "#8c564b", "#17becf"];
const CURSOR_COLOR = "#1d2330";

// Purging drops a plot's event handlers too, so they are bound again when it is redrawn.
function unplot(id) {
  const div = document.getElementById(id);
  if (div.data) Plotly.purge(div);
  delete div.dataset.synced;
}

// A panel's series is absent: say why in words where its plot would be.
function missing(id, text) {
  unplot(id);
  document.getElementById(id).hidden = true;
  const p = document.querySelector(`.series-missing[data-for="${id}"]`);
  p.textContent = text;
  p.hidden = false;
}

function present(id) {
  document.getElementById(id).hidden = false;
  document.querySelector(`.series-missing[data-for="${id}"]`).hidden = true;
}

// Transports as shaded bands, and the time cursor last (its index is shapes.length - 1).
function panelShapes(s, t0) {
  const bands = (s.lock_intervals || []).map(([a, b]) => ({
    type: "rect", xref: "x", yref: "paper", x0: s.t[a] ?? a, x1: s.t[Math.min(b, s.t.length - 1)] ?? b,
    y0: 0, y1: 1, fillcolor: "#2f6fdf", opacity: 0.08, line: { width: 0 }, layer: "below" }));
  return [...bands, { type: "line", name: "cursor", xref: "x", yref: "paper", x0: t0, x1: t0,
    y0: 0, y1: 1, line: { color: CURSOR_COLOR, width: 1.5 } }];
}

// Legends sit above the plot area in the top margin, so they never cover an axis title.
function panelLayout(s, yaxis, extra = {}) {
  return {
    margin: { t: 30, r: extra.yaxis2 ? 64 : 16, l: 64, b: 40 },
    xaxis: { title: { text: "time (s)", standoff: 4 }, range: [s.t[0], s.t[s.t.length - 1]], zeroline: false },
    yaxis: { automargin: true, zeroline: false, ...yaxis },
    legend: { orientation: "h", x: 0, xanchor: "left", y: 1.0, yanchor: "bottom", font: { size: 11 } },
    hovermode: "x", shapes: panelShapes(s, s.t[0]), ...extra,
  };
}

// Log-axis ticks chosen here, so labels never collide on a short panel: 1-2-5 steps inside a
// decade or two, else one power of ten every few decades; at most ~5 labels.
function logTicks(values) {
  const pos = values.filter((v) => Number.isFinite(v) && v > 0);
  const lo = Math.log10(Math.min(...pos)), hi = Math.log10(Math.max(...pos));
  const decades = [];
  for (let e = Math.floor(lo); e <= Math.ceil(hi); e++) decades.push(e);
  const within = (vs) => vs.filter((v) => Math.log10(v) >= lo - 1e-9 && Math.log10(v) <= hi + 1e-9);
  let ticks = decades.flatMap((e) => [1, 2, 5].map((m) => m * 10 ** e));
  if (within(ticks).length < 3) ticks = decades.flatMap((e) => [1, 1.5, 2, 3, 5, 7].map((m) => m * 10 ** e));
  if (hi - lo > 1.5) {
    const step = Math.max(1, Math.ceil((hi - lo) / 4));
    ticks = decades.filter((e) => e % step === 0).map((e) => 10 ** e);
  }
  ticks = within(ticks);
  if (ticks.length < 2) ticks = [10 ** lo, 10 ** hi];
  const label = (v) => (v >= 0.01 && v < 1e4 ? String(Number(v.toPrecision(2)))
    : v.toExponential(0).replace("e+", "e"));
  return { type: "log", tickvals: ticks, ticktext: ticks.map(label), tickfont: { size: 10 } };
}

function joints(s, first) {
  return Array.from({ length: 7 }, (_, j) => ({
    x: s.t, y: s.joints.map((q) => q[first + j]), name: `q${j + 1}`, mode: "lines",
    line: { width: 1.2, color: JOINT_COLORS[j] }, hovertemplate: `q${j + 1} %{y:.3f} rad<extra></extra>`,
  }));
}

// Summaries written before the measured series existed hold only the commanded one.
function hasMeasured(s) {
  return Array.isArray(s.measured_pos_err_cm) && Array.isArray(s.measured_rot_err_deg);
}

// X_LR error traces: measured solid (the joints reached, with tracking error), commanded dashed
// (what the pose lock sends, exact by construction); position on y (cm), orientation on y2
// (deg). Short names keep the legend on one line above the plot.
function errorTraces(s) {
  const series = [["commanded", "cmd", "", "dash"]];
  if (hasMeasured(s)) series.unshift(["measured", "measured", "measured_", "solid"]);
  return series.flatMap(([name, short, prefix, dash]) => [
    { x: s.t, y: s[`${prefix}pos_err_cm`], name: `${short} pos`, mode: "lines",
      line: { color: "#d33b3b", width: 1.6, dash }, hovertemplate: `${name} %{y:.4f} cm<extra></extra>` },
    { x: s.t, y: s[`${prefix}rot_err_deg`], name: `${short} rot`, mode: "lines", yaxis: "y2",
      line: { color: "#e8812b", width: 1.6, dash }, hovertemplate: `${name} %{y:.4f}°<extra></extra>` },
  ]);
}

// Draws every panel into the _episode_plots.html markup, or says why it cannot (`err`: the
// summary request's failure, if any; `index`: the episode's index in words); Plotly's promises.
function drawEpisodePlots(s, err, index) {
  const drawn = [];
  if (!(s && Array.isArray(s.t) && s.t.length)) {
    const why = !(err instanceof Error) ? "its summary holds no samples"
      : err.status === 404 ? "no plot summary was written for it (the worker writes one when it records an episode)"
      : err.message;
    PANELS.forEach(unplot);
    document.getElementById("episode-plot").hidden = true;
    const note = document.getElementById("no-plots");
    note.textContent = `No plots for episode ${index}: ${why}.`;
    note.hidden = false;
    return drawn;
  }
  document.getElementById("episode-plot").hidden = false;
  document.getElementById("no-plots").hidden = true;
  const opts = { responsive: true, displaylogo: false };
  for (const [id, first] of ARMS) {
    if (!Array.isArray(s.joints) || !s.joints.length || s.joints[0].length < first + 7) {
      missing(id, `Episode ${index} has no joint angles for this arm in its summary.`);
      continue;
    }
    present(id);
    drawn.push(Plotly.react(id, joints(s, first), panelLayout(s, { title: { text: "angle (rad)" } }), opts));
  }
  if (!(s.lock_intervals || []).length || !Array.isArray(s.pos_err_cm)) {
    missing("plot-error", `No transport in episode ${index}: the two grippers never held the box `
      + "together under the pose lock, so there is no constraint error to show.");
  } else {
    present("plot-error");
    drawn.push(Plotly.react("plot-error", errorTraces(s), panelLayout(s, { title: { text: "position (cm)" }, rangemode: "tozero" }, {
      yaxis2: { title: { text: "orientation (deg)" }, overlaying: "y", side: "right",
                rangemode: "tozero", zeroline: false, showgrid: false, automargin: true,
                tickmode: "auto", nticks: 6 } }), opts));
    if (!hasMeasured(s)) {
      const note = document.querySelector('.series-missing[data-for="plot-error"]');
      note.textContent = `Episode ${index}'s summary was written before the measured error was `
        + "added to it, so only the commanded error is shown (dashed); the pose lock keeps that "
        + "one at 0. Episodes recorded from now on show the measured error too.";
      note.hidden = false;
    }
  }
  const K = Array.isArray(s.K) ? s.K.map((k) => (Number.isFinite(k) && k > 0 ? k : null)) : [];
  if (!K.some((k) => k !== null)) {
    missing("plot-curvature", `Episode ${index} has no curvature in its summary (K is computed `
      + "by the worker when it records an episode; this one has none or only singular samples).");
  } else {
    present("plot-curvature");
    drawn.push(Plotly.react("plot-curvature", [{ x: s.t, y: K, name: "K", mode: "lines", connectgaps: false,
      line: { color: "#6b4bd6", width: 1.4 }, hovertemplate: "K %{y:.3g}<extra></extra>", showlegend: false }],
      panelLayout(s, { title: { text: "K (rad⁻⁴)" }, ...logTicks(K) }), opts));
  }
  return drawn;
}

// Zooming one plot's time axis zooms all of them; with `onSeek`, clicking a plot calls it with
// the sample index under the pointer. `times()` is the shown episode's t (read at event time:
// a plot keeps its handlers across episodes). The sync flag lives on the container element.
// `panels` and `boxId`: another set of multiples on the same time axis (session_plots.js).
function syncEpisodePlots(times, onSeek = null, panels = PANELS, boxId = "episode-plot") {
  const box = document.getElementById(boxId);
  for (const id of panels) {
    const div = document.getElementById(id);
    if (div.hidden || div.dataset.synced || !div.data) continue;  // not plotted: nothing to bind
    div.dataset.synced = "1";
    if (onSeek) div.on("plotly_click", (ev) => { if (ev.points.length) onSeek(ev.points[0].pointIndex); });
    div.on("plotly_relayout", (ev) => {
      if (box.dataset.syncing) return;
      const t = times();
      const range = ev["xaxis.range[0]"] !== undefined ? [ev["xaxis.range[0]"], ev["xaxis.range[1]"]]
        : ev["xaxis.range"] ? ev["xaxis.range"]
        : ev["xaxis.autorange"] ? [t[0], t[t.length - 1]] : null;
      if (!range) return;
      box.dataset.syncing = "1";
      Promise.all(panels.filter((o) => o !== id && !document.getElementById(o).hidden)
        .map((o) => Plotly.relayout(o, { "xaxis.range": range }))).finally(() => { delete box.dataset.syncing; });
    });
  }
}

// Every shown panel's time cursor to time t (s).
function moveEpisodeCursors(t, panels = PANELS) {
  for (const id of panels) {
    const div = document.getElementById(id);
    if (div.hidden || !div.layout || !div.layout.shapes) continue;
    const i = div.layout.shapes.length - 1;
    Plotly.relayout(div, { [`shapes[${i}].x0`]: t, [`shapes[${i}].x1`]: t });
  }
}
