// Dataset page: edit labels, create subset views, and browse an episode as LeRobot's visualizer
// does (camera frames on a scrubber synced to small-multiple plots: joints per arm, constraint
// error, curvature); export the dataset (LeRobot v3 zip) or one episode's cameras (MP4).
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

class Visualizer {
  constructor() {
    this.slider = document.getElementById("scrubber");
    this.playButton = document.getElementById("play");
    this.timer = null;
    this.t = [];
    this.k = 0;
    this.frames = { cameras: [], frames: 0 };
    this.request = 0;  // the latest load wins when rows are clicked quickly
    this.slider.addEventListener("input", () => this.seek(Number(this.slider.value)));
    this.playButton.addEventListener("click", () => (this.timer ? this.pause() : this.play()));
  }

  async load(row) {
    const request = ++this.request;
    this.pause();
    this.episodeId = row.getAttribute("data-episode-id");
    const index = row.getAttribute("data-episode-index");
    document.querySelectorAll("#episodes-table tr.selected").forEach((r) => r.classList.remove("selected"));
    row.classList.add("selected");
    document.getElementById("episode-title").textContent = `Episode ${index}`;
    const [summary, frames] = await Promise.all([
      api("GET", `/api/episodes/${this.episodeId}/summary.json`).catch((err) => err),
      api("GET", `/api/episodes/${this.episodeId}/frames`).catch((err) => err),
    ]);
    if (request !== this.request) return;
    this.showFrames(frames, index);
    await Promise.all(this.plot(summary instanceof Error ? null : summary, summary, index));
    if (request !== this.request) return;
    const n = this.t.length || this.frames.frames;
    this.slider.max = String(Math.max(n - 1, 0));
    this.slider.disabled = n < 2;
    this.playButton.disabled = n < 2;
    this.seek(0);
    document.getElementById("visualizer").dataset.episodeId = this.episodeId;  // shown: frames, plots
  }

  showFrames(info, index) {
    const box = document.getElementById("frames");
    const note = document.getElementById("no-frames");
    box.replaceChildren();
    this.frames = info instanceof Error ? { cameras: [], frames: 0 } : info;
    if (info instanceof Error) {
      const why = info.detail && info.detail.length ? info.detail[0].msg : info.message;
      note.textContent = `No camera frames for episode ${index}: ${why}.`;
    } else if (!info.cameras.length) {
      note.textContent = "This dataset records no camera images (state observations): there are "
        + "no frames to show. The slider still moves the time cursor on the plots.";
    }
    note.hidden = this.frames.cameras.length > 0;
    box.hidden = !note.hidden;
    for (const cam of this.frames.cameras) {
      const fig = document.createElement("figure");
      const img = document.createElement("img");
      img.className = "frame";
      img.dataset.camera = cam;
      img.alt = `${cam} frame`;
      const cap = document.createElement("figcaption");
      cap.textContent = `${cam} (${info.width}×${info.height})`;
      fig.append(img, cap);
      box.append(fig);
    }
  }

  // Draws every panel (or says why it cannot); returns Plotly's promises.
  plot(s, err, index) {
    const drawn = [];
    this.t = s && Array.isArray(s.t) ? s.t : [];
    if (!this.t.length) {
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
                  rangemode: "tozero", zeroline: false, showgrid: false, automargin: true } }), opts));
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
    Promise.all(drawn).then(() => this.syncPlots());
    return drawn;
  }

  // Clicking a plot seeks there; zooming one plot's time axis zooms all of them.
  syncPlots() {
    for (const id of PANELS) {
      const div = document.getElementById(id);
      if (div.hidden || div.dataset.synced) continue;
      div.dataset.synced = "1";
      div.on("plotly_click", (ev) => { if (ev.points.length) this.seek(ev.points[0].pointIndex); });
      div.on("plotly_relayout", (ev) => {
        if (this.syncing) return;
        const range = ev["xaxis.range[0]"] !== undefined ? [ev["xaxis.range[0]"], ev["xaxis.range[1]"]]
          : ev["xaxis.range"] ? ev["xaxis.range"]
          : ev["xaxis.autorange"] ? [this.t[0], this.t[this.t.length - 1]] : null;
        if (!range) return;
        this.syncing = true;
        Promise.all(PANELS.filter((o) => o !== id && !document.getElementById(o).hidden)
          .map((o) => Plotly.relayout(o, { "xaxis.range": range }))).finally(() => { this.syncing = false; });
      });
    }
  }

  seek(k) {
    const n = Math.max(this.t.length, this.frames.frames, 1);
    this.k = Math.min(Math.max(0, Math.round(k)), n - 1);
    this.slider.value = String(this.k);
    const t = this.t.length ? this.t[Math.min(this.k, this.t.length - 1)] : this.k;
    const fi = Math.min(this.k, this.frames.frames - 1);
    for (const img of document.querySelectorAll("#frames img.frame")) {
      img.src = `/api/episodes/${this.episodeId}/frames/${img.dataset.camera}/${fi}.png`;
    }
    if (this.timer && fi + 1 < this.frames.frames) {  // fetch the next frame while this one shows
      for (const cam of this.frames.cameras) new Image().src = `/api/episodes/${this.episodeId}/frames/${cam}/${fi + 1}.png`;
    }
    document.getElementById("scrub-time").textContent = this.t.length
      ? `t = ${t.toFixed(2)} s · frame ${this.k} / ${n - 1}` : `frame ${this.k} / ${n - 1}`;
    this.moveCursors(t);
  }

  moveCursors(t) {
    for (const id of PANELS) {
      const div = document.getElementById(id);
      if (div.hidden || !div.layout || !div.layout.shapes) continue;
      const i = div.layout.shapes.length - 1;
      Plotly.relayout(div, { [`shapes[${i}].x0`]: t, [`shapes[${i}].x1`]: t });
    }
  }

  play() {
    const n = Number(this.slider.max) + 1;
    if (n < 2) return;
    if (this.k >= n - 1) this.seek(0);
    const dt = this.t.length > 1 ? (this.t[this.t.length - 1] - this.t[0]) / (this.t.length - 1) : 0.1;
    this.playButton.textContent = "❚❚ pause";
    this.timer = setInterval(() => {
      if (this.k >= n - 1) { this.pause(); return; }
      this.seek(this.k + 1);
    }, Math.max(dt * 1000, 30));
  }

  pause() {
    if (this.timer) clearInterval(this.timer);
    this.timer = null;
    this.playButton.textContent = "▶ play";
  }
}

const artifactUrl = (jobId, download) => `/api/jobs/${jobId}/artifact${download ? "?download=true" : ""}`;

// One line per finished LeRobot export of this dataset: a download link and what it holds.
function listExport(job) {
  const list = document.getElementById("export-list");
  if (list.querySelector(`[data-job-id="${job.id}"]`)) return;
  const r = job.result || {};
  const li = document.createElement("li");
  li.dataset.jobId = String(job.id);
  const a = document.createElement("a");
  a.href = artifactUrl(job.id, true);
  a.className = "export-download";
  a.textContent = (r.artifact || "").split("/").pop() || `export ${job.id}`;
  li.append(a, ` — LeRobot v3, ${r.episodes} episodes, ${r.frames} frames`
    + `${r.video_codec ? `, ${r.cameras.length} camera video(s) (${r.video_codec})` : ", no video"}`
    + `, ${(r.bytes / 1e6).toFixed(2)} MB (job ${job.id})`);
  list.prepend(li);
}

function showEpisodeVideo(job) {
  const box = document.getElementById("episode-video");
  const r = job.result || {};
  document.getElementById("episode-video-title").textContent =
    `Episode ${r.episode_index}: ${r.cameras.join(", ")} (${r.frames} frames) `;
  const a = document.createElement("a");
  a.href = artifactUrl(job.id, true);
  a.className = "video-download";
  a.textContent = "download MP4";
  document.getElementById("episode-video-title").append(a);
  document.getElementById("episode-video-player").src = artifactUrl(job.id, false);
  box.hidden = false;
}

async function loadExports(datasetId) {
  try {
    const list = await api("GET", "/api/jobs?kind=export_lerobot&state=succeeded&limit=1000");
    list.jobs.filter((j) => Number(j.params.dataset_id) === Number(datasetId)).reverse().forEach(listExport);
  } catch (err) { showNotice(`Could not list exports: ${err.message}`); }
}

// The outcome counts as labelled: a manual override counts instead of the automatic outcome.
function recountOutcomes() {
  const el = document.getElementById("outcome-counts");
  if (!el) return;
  const counts = {};
  let overridden = 0;
  for (const row of document.querySelectorAll("#episodes-table tr[data-episode-id]")) {
    const manual = row.dataset.outcomeManual;
    const o = manual || row.dataset.outcomeAuto;
    if (manual) overridden += 1;
    if (o) counts[o] = (counts[o] || 0) + 1;
  }
  el.textContent = el.dataset.outcomes.split(",").map((o) => counts[o] || 0).join("/");
  document.getElementById("outcome-overrides").textContent = overridden ? `(${overridden} overridden)` : "";
}

async function saveLabels(row) {
  const id = row.getAttribute("data-episode-id");
  const name = `Episode ${row.getAttribute("data-episode-index")}`;
  const outcome = row.querySelector(".lbl-outcome").value;
  const body = {
    outcome_manual: outcome || null,
    include: row.querySelector(".lbl-include").checked,
    tags: row.querySelector(".lbl-tags").value.split(",").map((t) => t.trim()).filter(Boolean),
    note: row.querySelector(".lbl-note").value,
  };
  try {
    await api("PATCH", `/api/episodes/${id}`, body);
    row.dataset.outcomeManual = outcome;
    recountOutcomes();
    showNotice(`${name} saved`, "info");
  } catch (err) { showNotice(`Could not save ${name.toLowerCase()}: ${err.message}`); }
}

document.addEventListener("DOMContentLoaded", () => {
  const datasetId = pageData().datasetId;
  // A thumbnail the dataset has no images for is dropped (state-only datasets).
  for (const img of document.querySelectorAll("#episodes-table img.thumb")) {
    if (img.complete && img.naturalWidth === 0) img.remove();
    else img.addEventListener("error", () => img.remove());
  }
  const viz = document.getElementById("scrubber") ? new Visualizer() : null;

  document.getElementById("episodes-table").addEventListener("click", (ev) => {
    const row = ev.target.closest("tr[data-episode-id]");
    if (!row) return;
    if (ev.target.classList.contains("lbl-save")) saveLabels(row);
    if (ev.target.classList.contains("show-plot") && viz) viz.load(row);
    if (ev.target.classList.contains("export-mp4")) exportVideo(row.getAttribute("data-episode-id"));
  });

  const exportBody = document.getElementById("export-jobs-body");
  async function exportVideo(episodeId) {
    const job = await launchJob("export_episode_video", { episode_id: Number(episodeId) });
    if (job) watchInTable(exportBody, job, { onDone: (j) => { if (j.state === "succeeded") showEpisodeVideo(j); } });
  }
  document.getElementById("lerobot-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const codec = document.getElementById("lerobot-codec");
    const params = { dataset_id: Number(datasetId) };
    if (codec) params.video_codec = codec.value;
    const job = await launchJob("export_lerobot", params);
    if (job) watchInTable(exportBody, job, { onDone: (j) => { if (j.state === "succeeded") listExport(j); } });
  });
  loadExports(datasetId);

  document.getElementById("subset-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const body = {
      name: field("sub-name"), n: numberField("sub-n"), mode: field("sub-mode"),
      seed: numberField("sub-seed"),
    };
    try {
      const ds = await api("POST", `/api/datasets/${datasetId}/subset`, body);
      window.location.href = `/datasets/${ds.id}`;
    } catch (err) { showNotice(`Could not create subset: ${err.message}`); }
  });

  const first = document.querySelector("#episodes-table tr[data-episode-id]");
  if (first && viz) viz.load(first);
});
