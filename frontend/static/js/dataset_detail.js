// Dataset page: edit labels, create subset views, plot joints and constraint error per episode,
// export the dataset (LeRobot v3 zip) or one episode's cameras (MP4) and link what the jobs wrote.
"use strict";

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

async function saveLabels(row) {
  const id = row.getAttribute("data-episode-id");
  const outcome = row.querySelector(".lbl-outcome").value;
  const body = {
    outcome_manual: outcome || null,
    include: row.querySelector(".lbl-include").checked,
    tags: row.querySelector(".lbl-tags").value.split(",").map((t) => t.trim()).filter(Boolean),
    note: row.querySelector(".lbl-note").value,
  };
  try {
    await api("PATCH", `/api/episodes/${id}`, body);
    showNotice(`Episode ${id} saved`, "info");
  } catch (err) { showNotice(`Could not save episode ${id}: ${err.message}`); }
}

async function plotEpisode(id) {
  let s;
  try { s = await api("GET", `/api/episodes/${id}/summary.json`); }
  catch (err) { showNotice(`No plot data for episode ${id}: ${err.message}`); return; }
  const traces = [];
  for (let j = 0; j < s.joints[0].length; j++) {
    traces.push({ x: s.t, y: s.joints.map((q) => q[j]), name: `q${j + 1}`, mode: "lines",
                  line: { width: 1 }, yaxis: "y" });
  }
  traces.push({ x: s.t, y: s.pos_err_cm, name: "pos err (cm)", mode: "lines", yaxis: "y2",
                line: { color: "#d33b3b", width: 2 } });
  traces.push({ x: s.t, y: s.rot_err_deg, name: "rot err (deg)", mode: "lines", yaxis: "y2",
                line: { color: "#e8812b", width: 2, dash: "dot" } });
  if (s.K) {
    traces.push({ x: s.t, y: s.K, name: "Kretschmann K", mode: "lines", yaxis: "y3",
                  line: { color: "#6b4bd6", width: 1.5 } });
  }
  const shapes = (s.lock_intervals || []).map(([a, b]) => ({ type: "rect", xref: "x", yref: "paper",
    x0: a, x1: b, y0: 0, y1: 1, fillcolor: "#2f6fdf", opacity: 0.08, line: { width: 0 } }));
  Plotly.newPlot("episode-plot", traces, {
    margin: { t: 10, r: 60, l: 50, b: 40 }, shapes,
    xaxis: { title: { text: "time (s)" }, anchor: "y2" },
    yaxis: { title: { text: "joint angle (rad)" }, domain: [0.5, 1] },
    yaxis2: { title: { text: "X_LR error" }, domain: [0, 0.2] },
    yaxis3: { title: { text: "K (rad⁻⁴)" }, domain: [0.25, 0.45], type: "log" },
    legend: { orientation: "h" },
  }, { responsive: true });
  document.getElementById("plot-title").textContent = `${id}`;
}

document.addEventListener("DOMContentLoaded", () => {
  const datasetId = pageData().datasetId;
  // A thumbnail the dataset has no images for is dropped (state-only datasets).
  for (const img of document.querySelectorAll("#episodes-table img.thumb")) {
    if (img.complete && img.naturalWidth === 0) img.remove();
    else img.addEventListener("error", () => img.remove());
  }

  document.getElementById("episodes-table").addEventListener("click", (ev) => {
    const row = ev.target.closest("tr[data-episode-id]");
    if (!row) return;
    if (ev.target.classList.contains("lbl-save")) saveLabels(row);
    if (ev.target.classList.contains("show-plot")) plotEpisode(row.getAttribute("data-episode-id"));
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
  if (first) plotEpisode(first.getAttribute("data-episode-id"));
});
