// Teleop and replay pages: start/stop the worker job, poll its status, embed its viser view.
"use strict";

function viserSrc(url) {
  // The worker reports http://127.0.0.1:PORT/; the browser reaches it on the page's host.
  const u = new URL(url);
  u.hostname = window.location.hostname;
  return u.toString();
}

function embed(frame, url) {
  const src = viserSrc(url);
  if (frame.dataset.src !== src) {
    frame.dataset.src = src;
    frame.src = src;
  }
  frame.hidden = false;
}

function teleopPage() {
  const frame = document.getElementById("teleop-frame");
  const stopBtn = document.getElementById("teleop-stop");
  const startBtn = document.getElementById("teleop-start");
  let current = null;

  async function poll() {
    try {
      const sessions = await api("GET", "/api/teleop/sessions");
      const s = sessions.length ? sessions[0] : null;
      current = s ? s.job.id : null;
      document.getElementById("teleop-job").textContent = s ? `#${s.job.id} (${s.job.state})` : "none";
      document.getElementById("teleop-status").textContent = s ? (s.status || s.job.state) : "—";
      document.getElementById("teleop-empty").hidden = !!s;
      stopBtn.disabled = !s;
      startBtn.disabled = !!s;
      if (s && s.url) embed(frame, s.url);
      if (!s) { frame.hidden = true; frame.removeAttribute("src"); frame.dataset.src = ""; }
    } catch (err) {
      showNotice(err.message);
    }
  }

  document.getElementById("teleop-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const params = {
      distribution: document.getElementById("tel-dist").value,
      seed: Number(document.getElementById("tel-seed").value),
      idle_timeout_s: Number(document.getElementById("tel-idle").value),
      dataset_name: document.getElementById("tel-dataset").value,
    };
    try {
      await api("POST", "/api/jobs", { kind: "teleop_session", params });
      showNotice("");
      await poll();
    } catch (err) {
      showNotice(err.message);
    }
  });

  stopBtn.addEventListener("click", async () => {
    if (current === null) return;
    try {
      await api("POST", `/api/jobs/${current}/cancel`);
      await poll();
    } catch (err) {
      showNotice(err.message);
    }
  });

  poll();
  setInterval(poll, 1000);
}

function replayPage(target) {
  // target: {episode_id: N} or {trial_id: N}
  const frame = document.getElementById("replay-frame");
  const stopBtn = document.getElementById("replay-stop");
  let jobId = null;

  async function poll() {
    if (jobId === null) return;
    try {
      const s = await api("GET", `/api/teleop/sessions/${jobId}`);
      document.getElementById("replay-job").textContent = `#${s.job.id} (${s.job.state})`;
      document.getElementById("replay-status").textContent = s.status || s.job.state;
      stopBtn.disabled = s.job.state !== "running" && s.job.state !== "queued";
      if (s.url) embed(frame, s.url);
      else if (s.job.state !== "queued") frame.hidden = true;
    } catch (err) {
      showNotice(err.message);
    }
  }

  api("POST", "/api/teleop/replays", target)
    .then((s) => { jobId = s.job.id; poll(); })
    .catch((err) => showNotice(err.message));

  stopBtn.addEventListener("click", async () => {
    if (jobId === null) return;
    try {
      await api("POST", `/api/jobs/${jobId}/cancel`);
      await poll();
    } catch (err) {
      showNotice(err.message);
    }
  });
  setInterval(poll, 1000);
}
