// Jobs page: launch form + the 50 newest jobs, each a job row with when it ran, links to what it
// produced, its parameters and result (folded, so a large result never stretches the page),
// and a cancel button while it runs.
"use strict";

function formatResult(result) {
  // Versions (selftest) as one compact line; other results as indented JSON.
  if (result.versions) {
    return Object.entries(result.versions).map(([k, v]) => `${k} ${v}`).join(" · ");
  }
  return JSON.stringify(result, null, 1);
}

function formatDuration(seconds) {
  if (seconds < 60) return `${seconds.toFixed(1)} s`;
  if (seconds < 3600) return `${Math.floor(seconds / 60)} min ${Math.round(seconds % 60)} s`;
  return `${Math.floor(seconds / 3600)} h ${Math.round((seconds % 3600) / 60)} min`;
}

// The API's timestamps are UTC without a zone suffix.
const parseTime = (t) => (t ? new Date(/[zZ]|[+-]\d\d:?\d\d$/.test(t) ? t : `${t}Z`) : null);

function durationText(job) {
  const start = parseTime(job.started_at);
  if (!start) return "";
  const end = parseTime(job.finished_at) || new Date();
  return formatDuration(Math.max(0, (end - start) / 1000)) + (job.finished_at ? "" : " so far");
}

// Links to the rows and files a job's result names (and the dataset it read).
function producedLinks(job) {
  const r = job.result || {};
  const p = job.params || {};
  const links = [];
  if (r.dataset_id !== undefined) links.push([`/datasets/${r.dataset_id}`, `dataset ${r.dataset_id}`]);
  if (r.policy_id !== undefined) links.push([`/training/${r.policy_id}`, `policy ${r.policy_id}`]);
  if (r.run_id !== undefined) links.push([`/evaluation/${r.run_id}`, `run ${r.run_id}`]);
  if (r.artifact && job.state === "succeeded") {
    links.push([`/api/jobs/${job.id}/artifact?download=true`, `download ${r.artifact.split("/").pop()}`]);
  }
  if (r.url && !jobFinished(job)) links.push([r.url, "open viewer"]);
  const src = p.source_dataset_id ?? (r.dataset_id === undefined ? p.dataset_id : undefined);
  if (src !== undefined) links.push([`/datasets/${src}`, `from dataset ${src}`]);
  return links;
}

function jobsTableRow(job, openIds) {
  const row = jobRow(job);
  const created = document.createElement("td");
  created.className = "job-created";
  const c = parseTime(job.created_at);
  // ISO, in UTC, as every other page writes times (toLocaleString would follow the browser)
  created.textContent = c ? `${c.toISOString().slice(0, 19).replace("T", " ")} UTC` : "";
  created.title = c ? c.toLocaleString() : "";
  const duration = document.createElement("td");
  duration.className = "job-duration";
  duration.textContent = durationText(job);
  const produced = document.createElement("td");
  produced.className = "job-produced";
  for (const [href, text] of producedLinks(job)) {
    const a = document.createElement("a");
    a.href = href;
    a.textContent = text;
    produced.append(a, " ");
  }
  const result = document.createElement("td");
  const summary = job.result && job.result.versions ? formatResult(job.result) : "";
  if (summary) {
    const line = document.createElement("div");
    line.className = "result";
    line.textContent = summary;
    result.append(line);
  }
  const details = document.createElement("details");
  details.className = "job-details";
  details.open = openIds.has(job.id);
  details.addEventListener("toggle", () => { if (details.open) openIds.add(job.id); else openIds.delete(job.id); });
  const sum = document.createElement("summary");
  sum.textContent = `parameters${job.result ? " and result" : ""}`;
  const pre = document.createElement("pre");
  pre.className = "result";
  pre.style.whiteSpace = "pre-wrap";
  pre.style.maxWidth = "40em";
  pre.style.maxHeight = "24em";
  pre.style.overflow = "auto";
  pre.textContent = `params ${JSON.stringify(job.params, null, 1)}`
    + (job.result ? `\nresult ${JSON.stringify(job.result, null, 1)}` : "");
  details.append(sum, pre);
  result.append(details);
  const cancel = document.createElement("td");
  if (!jobFinished(job)) {
    const btn = document.createElement("button");
    btn.className = "secondary";
    btn.dataset.cancel = String(job.id);
    btn.textContent = "cancel";
    cancel.append(btn);
  }
  row.append(created, duration, produced, result, cancel);
  return row;
}

document.addEventListener("DOMContentLoaded", () => {
  const body = document.querySelector("#jobs-table tbody");
  const empty = `<tr><td colspan="9" class="empty">No jobs yet.</td></tr>`;
  const openIds = new Set();
  const refresh = () => api("GET", "/api/jobs?limit=50").then((data) => {
    if (data.jobs.length) body.replaceChildren(...data.jobs.map((j) => jobsTableRow(j, openIds)));
    else body.innerHTML = empty;
  });
  poll(refresh);

  document.getElementById("job-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const kind = field("job-kind");
    const params = kind === "noop" ? { seconds: parseFloat(field("job-seconds")) } : {};
    if (await launchJob(kind, params)) refresh();
  });

  document.getElementById("job-kind").addEventListener("change", (ev) => {
    document.querySelectorAll(".noop-only").forEach((el) => { el.hidden = ev.target.value !== "noop"; });
  });

  body.addEventListener("click", async (ev) => {
    const id = ev.target.getAttribute("data-cancel");
    if (id) { await cancelJob(id); refresh(); }
  });
});
