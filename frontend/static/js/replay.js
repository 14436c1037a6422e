// Replay page: open (or reuse) the worker's replay job of this episode or trial, follow it,
// embed its viser view, close it.
"use strict";

document.addEventListener("DOMContentLoaded", async () => {
  const frame = document.getElementById("replay-frame");
  const stopBtn = document.getElementById("replay-stop");
  const { episodeId, trialId } = pageData();
  const target = episodeId ? { episode_id: Number(episodeId) } : { trial_id: Number(trialId) };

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
  const session = () => api("GET", `/api/teleop/sessions/${jobId}`);
  poll(session, { onValue: show, done: (s) => jobFinished(s.job) });
  stopBtn.addEventListener("click", async () => {
    await cancelJob(jobId);
    show(await session());
  });
});
