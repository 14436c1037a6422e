// Dataset page: edit labels, create subset views, plot joints and constraint error per episode.
"use strict";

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
  });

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
