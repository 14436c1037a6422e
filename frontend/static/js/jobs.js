// Jobs page: launch form + a table of jobs with live progress bars (polls /api/jobs).
"use strict";

function formatResult(result) {
  // Versions (selftest) as one compact line; other results as JSON.
  if (result.versions) {
    return Object.entries(result.versions).map(([k, v]) => `${k} ${v}`).join(" · ");
  }
  return JSON.stringify(result);
}

function jobRow(job) {
  const pct = Math.round(job.progress * 100);
  const result = job.state === "failed" ? (job.error || "").split("\n").filter(Boolean).slice(-1)[0] || ""
    : job.result ? formatResult(job.result) : "";
  const cancel = job.state === "queued" || job.state === "running"
    ? `<button class="secondary" data-cancel="${job.id}">cancel</button>` : "";
  return `<tr data-job-id="${job.id}" data-state="${job.state}">
    <td>${job.id}</td><td>${escapeHtml(job.kind)}</td>
    <td class="state ${job.state}">${job.state}</td>
    <td><div class="bar ${job.state}" role="progressbar" aria-valuenow="${pct}" aria-valuemin="0" aria-valuemax="100"><i style="width:${pct}%"></i></div> ${pct}%</td>
    <td>${escapeHtml(job.message || "")}</td>
    <td><pre class="result">${escapeHtml(result)}</pre></td><td>${cancel}</td></tr>`;
}

async function refreshJobs() {
  try {
    const data = await api("GET", "/api/jobs?limit=50");
    const body = document.querySelector("#jobs-table tbody");
    body.innerHTML = data.jobs.length ? data.jobs.map(jobRow).join("")
      : `<tr><td colspan="7" class="empty">No jobs yet.</td></tr>`;
  } catch (err) {
    showNotice(`Could not load jobs: ${err.message}`);
  }
}

document.getElementById("job-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const kind = document.getElementById("job-kind").value;
  const params = {};
  if (kind === "noop") params.seconds = parseFloat(document.getElementById("job-seconds").value);
  try {
    const job = await api("POST", "/api/jobs", { kind, params });
    showNotice(`Job ${job.id} (${job.kind}) queued`, "info");
    refreshJobs();
  } catch (err) {
    showNotice(`Could not launch: ${err.message}`);
  }
});

document.getElementById("job-kind").addEventListener("change", (ev) => {
  document.querySelectorAll(".noop-only").forEach((el) => { el.hidden = ev.target.value !== "noop"; });
});

document.querySelector("#jobs-table").addEventListener("click", async (ev) => {
  const id = ev.target.getAttribute("data-cancel");
  if (!id) return;
  try { await api("POST", `/api/jobs/${id}/cancel`); refreshJobs(); }
  catch (err) { showNotice(`Could not cancel: ${err.message}`); }
});

refreshJobs();
setInterval(refreshJobs, 1000);
