// Datasets page: launch generate/perturb jobs, show their progress, reload when one finishes.
"use strict";

const watched = new Set();

function num(id) { return Number(document.getElementById(id).value); }
function val(id) { return document.getElementById(id).value; }

async function launch(kind, params) {
  try {
    const job = await api("POST", "/api/jobs", { kind, params });
    showNotice(`Job ${job.id} (${kind}) queued`, "info");
    watched.add(job.id);
    pollJobs();
  } catch (err) {
    showNotice(`Could not launch ${kind}: ${err.message}`);
  }
}

document.getElementById("generate-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  launch("generate_demos", {
    name: val("gen-name"), n_episodes: num("gen-n"), seed: num("gen-seed"),
    distribution: val("gen-dist"), obs_mode: val("gen-mode"), image_size: num("gen-size"),
    processes: num("gen-procs"), grip_force_n: num("gen-grip"),
  });
});

document.getElementById("perturb-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  launch("perturb_dataset", {
    source_dataset_id: num("pert-source"), name: val("pert-name"), eta: num("pert-eta"),
    seed: num("pert-seed"), arm: val("pert-arm"),
  });
});

async function pollJobs() {
  if (!watched.size) return;
  const rows = [];
  let finished = false;
  for (const id of watched) {
    try {
      const job = await api("GET", `/api/jobs/${id}`);
      const pct = Math.round(job.progress * 100);
      rows.push(`<tr data-job-id="${job.id}" data-state="${job.state}"><td>job ${job.id} ${escapeHtml(job.kind)}</td>
        <td><div class="bar ${job.state}" role="progressbar" aria-valuenow="${pct}"><i style="width:${pct}%"></i></div> ${pct}%</td>
        <td class="state ${job.state}">${job.state}</td><td>${escapeHtml(job.state === "failed" ? (job.error || "").trim().split("\n").pop() : job.message)}</td></tr>`);
      if (["succeeded", "failed", "cancelled"].includes(job.state)) {
        watched.delete(id);
        finished = finished || job.state === "succeeded";
        if (job.state === "failed") showNotice(`Job ${job.id} failed: ${(job.error || "").trim().split("\n").pop()}`);
      }
    } catch (err) { watched.delete(id); }
  }
  document.getElementById("dataset-jobs").hidden = rows.length === 0;
  document.getElementById("dataset-jobs-body").innerHTML = rows.join("");
  if (finished) window.location.reload();
}

setInterval(pollJobs, 1000);
