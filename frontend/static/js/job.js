// The job component every page uses: launch a job, watch it through GET /api/jobs/{id}, show
// it (the `progress_bar` macro's bar, its state, its message or last error line), cancel it.
// `poll` is the one polling loop of the frontend.
"use strict";

const FINISHED_STATES = ["succeeded", "failed", "cancelled"];

function jobFinished(job) { return FINISHED_STATES.includes(job.state); }

function lastErrorLine(job) {
  return (job.error || "").split("\n").map((l) => l.trim()).filter(Boolean).pop() || "";
}

// Call `load` now and again `intervalMs` after each answer, handing the value to `onValue`,
// until `done(value)`. A failed call goes to the notice and polling goes on. Returns {stop}.
function poll(load, { onValue = () => {}, done = () => false, intervalMs = 1000 } = {}) {
  let timer = null;
  let stopped = false;
  async function tick() {
    try {
      const value = await load();
      if (stopped) return;
      await onValue(value);
      if (done(value)) stopped = true;
    } catch (err) { showNotice(err.message); }
    if (!stopped) timer = setTimeout(tick, intervalMs);
  }
  tick();
  return { stop() { stopped = true; clearTimeout(timer); } };
}

// Watch job `id` until it finishes: `onUpdate(job)` on every answer, then `onDone(job)`.
// A failure also goes to the notice as "<name> failed: <last error line>".
function watchJob(id, { onUpdate = () => {}, onDone = () => {}, name = `Job ${id}`, intervalMs = 1000 } = {}) {
  return poll(() => api("GET", `/api/jobs/${id}`), {
    intervalMs,
    done: jobFinished,
    onValue: async (job) => {
      await onUpdate(job);
      if (!jobFinished(job)) return;
      if (job.state === "failed") showNotice(`${name} failed: ${lastErrorLine(job)}`);
      await onDone(job);
    },
  });
}

// Show `job` in the pieces under `root` that are there: the progress bar and its percent,
// `.job-state`, and `.job-line` (the message, the last error line once it failed, or why a
// queued job waits: "waiting for a session slot: 2 of 2 in use").
function showJob(root, job) {
  const pct = Math.round((job.progress || 0) * 100);
  root.dataset.state = job.state;
  const bar = root.querySelector("[role=progressbar]");
  if (bar) {
    bar.className = `bar ${job.state}`;
    bar.setAttribute("aria-valuenow", String(pct));
    bar.firstElementChild.style.width = `${pct}%`;
  }
  const pctEl = root.querySelector(".pct");
  if (pctEl) pctEl.textContent = `${pct}%`;
  const state = root.querySelector(".job-state");
  if (state) { state.textContent = job.state; state.className = `job-state state ${job.state}`; }
  const line = root.querySelector(".job-line");
  if (line) {
    line.textContent = job.state === "failed" ? lastErrorLine(job)
      : (job.state === "queued" && job.waiting) || job.message || "";
  }
}

// A table row for `job` from base.html's job-row template: label, progress, state, line.
function jobRow(job) {
  const row = document.getElementById("job-row-template").content.firstElementChild.cloneNode(true);
  row.dataset.jobId = String(job.id);
  row.querySelector(".job-label").textContent = `job ${job.id} ${job.kind}`;
  showJob(row, job);
  return row;
}

// Add `job` to the table body `body` (unhiding its section) and keep its row live until it
// finishes; then `onDone(job)`.
function watchInTable(body, job, { name, onDone } = {}) {
  const row = jobRow(job);
  body.append(row);
  const section = body.closest("section");
  if (section) section.hidden = false;
  return watchJob(job.id, { name, onDone, onUpdate: (j) => showJob(row, j) });
}

// Queue a job; the notice says so or why not. Returns the job, or null when it was refused.
async function launchJob(kind, params) {
  try {
    const job = await api("POST", "/api/jobs", { kind, params });
    showNotice(`Job ${job.id} (${kind}) queued`, "info");
    return job;
  } catch (err) {
    showNotice(`Could not launch ${kind}: ${err.message}`);
    return null;
  }
}

// The notice about the session a page started follows its job (queued and why, running with its
// status line, ended or failed) instead of keeping launchJob's "queued" line after it starts.
// `statusOf(session)` is the page's status line; `fetchOne(id)` gets a session that has left
// the page's list (an ended one).
function sessionNotice(statusOf, fetchOne) {
  let launched = null;
  let said = "";
  return {
    start(id) { launched = id; said = ""; },
    async follow(sessions) {
      if (launched === null) return;
      const s = sessions.find((x) => x.job.id === launched) || await fetchOne(launched);
      const job = s.job;
      const stopped = (job.result || {}).stopped;
      const text = job.state === "queued" ? `Session #${job.id} queued: ${statusOf(s) || "waiting for a worker"}`
        : job.state === "running" ? `Session #${job.id} running: ${statusOf(s) || "starting"}`
        : job.state === "failed" ? `Session #${job.id} failed: ${lastErrorLine(job)}`
        : `Session #${job.id} ended (${job.state}${stopped ? `: ${stopped}` : ""})`;
      if (text !== said) showNotice(text, job.state === "failed" ? undefined : "info");
      said = text;
      if (jobFinished(job)) launched = null;
    },
  };
}

// Keep the teleop/replay session `id()` names alive while this page is open: a heartbeat
// every `intervalMs` and, when the page goes away, a beacon that says so; the worker ends a
// session whose page is gone (app/routes/teleop.py). `id()` may return null (no session).
function keepSessionAlive(id, { intervalMs = 3000 } = {}) {
  const url = (jobId, what) => `/api/teleop/sessions/${jobId}/${what}`;
  const beat = () => {
    const jobId = id();
    if (jobId !== null && jobId !== undefined) api("POST", url(jobId, "heartbeat")).catch(() => {});
  };
  beat();
  const timer = setInterval(beat, intervalMs);
  window.addEventListener("pagehide", () => {
    const jobId = id();
    if (jobId !== null && jobId !== undefined) navigator.sendBeacon(url(jobId, "close"));
  });
  // a reloaded or restored (back/forward cache) page beats again at once
  window.addEventListener("pageshow", (ev) => { if (ev.persisted) beat(); });
  return { stop() { clearInterval(timer); } };
}

async function cancelJob(id) {
  try { await api("POST", `/api/jobs/${id}/cancel`); } catch (err) { showNotice(`Could not cancel: ${err.message}`); }
}
