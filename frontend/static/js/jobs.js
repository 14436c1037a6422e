// Jobs page: launch form + the 50 newest jobs, each a job row with its result and cancel button.
"use strict";

function formatResult(result) {
  // Versions (selftest) as one compact line; other results as JSON.
  if (result.versions) {
    return Object.entries(result.versions).map(([k, v]) => `${k} ${v}`).join(" · ");
  }
  return JSON.stringify(result);
}

function jobsTableRow(job) {
  const row = jobRow(job);
  const result = document.createElement("td");
  const pre = document.createElement("pre");
  pre.className = "result";
  pre.textContent = job.result ? formatResult(job.result) : "";
  result.append(pre);
  const cancel = document.createElement("td");
  if (!jobFinished(job)) {
    const btn = document.createElement("button");
    btn.className = "secondary";
    btn.dataset.cancel = String(job.id);
    btn.textContent = "cancel";
    cancel.append(btn);
  }
  row.append(result, cancel);
  return row;
}

document.addEventListener("DOMContentLoaded", () => {
  const body = document.querySelector("#jobs-table tbody");
  const empty = `<tr><td colspan="6" class="empty">No jobs yet.</td></tr>`;
  const refresh = () => api("GET", "/api/jobs?limit=50").then((data) => {
    if (data.jobs.length) body.replaceChildren(...data.jobs.map(jobsTableRow));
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
