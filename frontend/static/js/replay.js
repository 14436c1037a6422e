// Replay page: open (or reuse) the worker's replay job of this episode, trial or hardware
// session log, follow it, embed its viser view, close it (the job also ends once this page is
// gone: heartbeats while open, a beacon on pagehide). On a hardware trial: the hand label form
// (POST /api/evals/{run}/trials/{i}/label).
"use strict";

document.addEventListener("DOMContentLoaded", async () => {
  const frame = document.getElementById("replay-frame");
  const stopBtn = document.getElementById("replay-stop");
  const { episodeId, trialId, sessionJobId, runId, trialIndex } = pageData();
  const target = episodeId ? { episode_id: Number(episodeId) }
    : trialId ? { trial_id: Number(trialId) } : { session_job_id: Number(sessionJobId) };

  const form = document.getElementById("label-form");
  if (form) {
    form.addEventListener("submit", async (ev) => {
      ev.preventDefault();
      const out = document.getElementById("label-result");
      try {
        const r = await api("POST", `/api/evals/${runId}/trials/${trialIndex}/label`, {
          outcome: field("label-outcome"), note: field("label-note"),
        });
        document.getElementById("trial-outcome").textContent = r.outcome;
        const h = r.hardware;
        const rate = h.binary_success.rate === null ? "—" : `${(100 * h.binary_success.rate).toFixed(0)}%`;
        out.textContent = `Saved ${r.outcome}. Run: ${h.n_labelled} of ${h.n_trials} labelled, binary success ${rate}.`;
      } catch (err) { out.textContent = `Not saved: ${err.message}`; }
    });
  }

  function show(s) {
    document.getElementById("replay-job").textContent = `#${s.job.id} (${s.job.state})`;
    document.getElementById("replay-status").textContent = s.status || s.job.state;
    stopBtn.disabled = jobFinished(s.job);
    if (s.url) embedViser(frame, s.url);
    else if (s.job.state !== "queued") frame.hidden = true;
  }

  let opened;
  try { opened = await api("POST", "/api/teleop/replays", target); }
  catch (err) { showNotice(err.message); return; }
  const jobId = opened.job.id;
  const alive = keepSessionAlive(() => jobId);
  const session = () => api("GET", `/api/teleop/sessions/${jobId}`);
  poll(session, {
    onValue: show,
    done: (s) => { const over = jobFinished(s.job); if (over) alive.stop(); return over; },
  });
  stopBtn.addEventListener("click", async () => {
    await cancelJob(jobId);
    show(await session());
  });
});
