// Dataset page: edit labels, create subset views, and browse an episode as LeRobot's visualizer
// does (camera frames on a scrubber synced to small-multiple plots, drawn by episode_plots.js:
// joints per arm, constraint error, curvature); export the dataset (LeRobot v3 zip) or one
// episode's cameras (MP4).
"use strict";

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

  // Draws every panel (episode_plots.js) or says why it cannot; returns Plotly's promises.
  // Clicking a plot seeks there; zooming one plot's time axis zooms all of them.
  plot(s, err, index) {
    this.t = s && Array.isArray(s.t) ? s.t : [];
    const drawn = drawEpisodePlots(s, err, index);
    Promise.all(drawn).then(() => syncEpisodePlots(() => this.t, (k) => this.seek(k)));
    return drawn;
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
    moveEpisodeCursors(t);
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
