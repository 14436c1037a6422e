// Replay page: open (or reuse) the worker's replay job of this episode, trial or hardware
// session log, follow it, embed its viser view, close it (the job also ends once this page is
// gone: heartbeats while open, a beacon on pagehide). On a hardware trial: the hand label form
// (POST /api/evals/{run}/trials/{i}/label). On an episode or a hardware session: its recorded
// series under the view (session_plots.js for a session), the time cursor following the
// replay's current time.
"use strict";

// The episode's summary plotted as the dataset page plots it (episode_plots.js); returns
// moveTo(t), which puts every plot's time cursor at t (s), also when called before they are drawn.
function episodeSeries(episodeId, index) {
  let times = [];
  let at = null;
  let drawn = false;
  api("GET", `/api/episodes/${episodeId}/summary.json`).catch((err) => err).then(async (s) => {
    const ok = !(s instanceof Error);
    times = ok && Array.isArray(s.t) ? s.t : [];
    await Promise.all(drawEpisodePlots(ok ? s : null, s, index));
    syncEpisodePlots(() => times);
    drawn = true;
    if (at !== null) moveEpisodeCursors(at);
  });
  return (t) => {
    if (typeof t !== "number" || t === at) return;
    at = t;
    if (drawn) moveEpisodeCursors(t);
  };
}

document.addEventListener("DOMContentLoaded", async () => {
  const frame = document.getElementById("replay-frame");
  const stopBtn = document.getElementById("replay-stop");
  const { episodeId, episodeIndex, trialId, sessionJobId, runId, trialIndex } = pageData();
  const plotted = (episodeId && document.getElementById("episode-plot"))
    || (sessionJobId && document.getElementById("session-plot"));
  const series = !plotted ? null
    : episodeId ? { moveTo: episodeSeries(episodeId, episodeIndex), retry: () => {} }
    : sessionSeries(sessionJobId);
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
    else if (s.job.state !== "queued") unembedViser(frame);
    if (series) {
      if (s.url) series.retry();  // a session's series exists once its replay has opened
      series.moveTo(s.t);
    }
  }

  let opened;
  try { opened = await api("POST", "/api/teleop/replays", target); }
  catch (err) { showNotice(err.message); return; }
  const jobId = opened.job.id;
  const alive = keepSessionAlive(() => jobId);
  const session = () => api("GET", `/api/teleop/sessions/${jobId}`);
  poll(session, {  // a few times a second where the plots' cursor follows the replay's time
    intervalMs: plotted ? 250 : 1000,
    onValue: show,
    done: (s) => { const over = jobFinished(s.job); if (over) alive.stop(); return over; },
  });
  stopBtn.addEventListener("click", async () => {
    await cancelJob(jobId);
    show(await session());
  });
});
