// Teleop page: start/stop the worker's session job, follow its status (a queued one says why it
// waits), embed its viser view, and keep the session alive while the page is open.
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  const frame = document.getElementById("teleop-frame");
  const stopBtn = document.getElementById("teleop-stop");
  const startBtn = document.getElementById("teleop-start");
  let current = null;

  function show(sessions) {
    const s = sessions.length ? sessions[0] : null;
    current = s ? s.job.id : null;
    document.getElementById("teleop-job").textContent = s ? `#${s.job.id} (${s.job.state})` : "none";
    document.getElementById("teleop-status").textContent = s ? (s.status || s.job.state) : "—";
    document.getElementById("teleop-empty").hidden = !!s;
    stopBtn.disabled = !s;
    startBtn.disabled = !!s;
    if (s && s.url) embedViser(frame, s.url);
    if (!s) unembedViser(frame);
  }
  const notice = sessionNotice((s) => s.status, (id) => api("GET", `/api/teleop/sessions/${id}`));
  const refresh = async () => {
    const sessions = await api("GET", "/api/teleop/sessions");
    show(sessions);
    await notice.follow(sessions);
  };
  keepSessionAlive(() => current);

  document.getElementById("teleop-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const job = await launchJob("teleop_session", {
      distribution: field("tel-dist"), seed: numberField("tel-seed"),
      idle_timeout_s: numberField("tel-idle"), dataset_name: field("tel-dataset"),
      world: field("tel-world"), grip_force_n: optionalNumber("tel-grip"),
    });
    if (job) { notice.start(job.id); await refresh(); }
  });

  stopBtn.addEventListener("click", async () => {
    if (current === null) return;
    await cancelJob(current);
    await refresh();
  });

  poll(refresh);
});
