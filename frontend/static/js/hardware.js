// Hardware page: start the worker's hardware_session job (hold, teleop or rollout), show the
// connector's live state (devices, rates, watchdog, e-stop), the teleop view, links to the
// session's log replay and its evaluation run, and the e-stop button (POST .../estop). While
// open, the page beats for its session; closing it ends the session (arms held).
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  const startBtn = document.getElementById("hw-start");
  const estopBtn = document.getElementById("hw-estop");
  const rows = document.querySelector("#hw-devices tbody");
  const frame = document.getElementById("hw-frame");
  const mode = document.getElementById("hw-mode");
  let current = null;
  let last = null;  // the newest session seen: its log stays replayable after it ends

  const showMode = () => {
    for (const el of document.querySelectorAll(".hw-teleop")) el.hidden = mode.value !== "teleop";
    for (const el of document.querySelectorAll(".hw-rollout")) el.hidden = mode.value !== "rollout";
  };
  mode.addEventListener("change", showMode);
  showMode();

  const fmt = (x, digits = 1) => (x === null || x === undefined ? "—" : Number(x).toFixed(digits));

  function showDevices(live) {
    const devices = (live && live.watchdog && live.watchdog.devices) || [];
    rows.innerHTML = devices.map((d) => `<tr><td>${escapeHtml(d.name)}</td><td>${fmt(d.rate_hz)}</td>`
      + `<td>${fmt(d.age_ms)}</td><td>${fmt(d.latency_ms)}</td><td>${d.received}</td><td>${d.warmup}</td>`
      + `<td>${d.repeated}</td><td>${escapeHtml(d.invalid || "")}</td></tr>`).join("");
    const wd = live && live.watchdog;
    document.getElementById("hw-watchdog").textContent = !wd ? "—"
      : live.estop ? `tripped: ${live.estop.reason}` : `armed (${fmt(wd.status_timeout_ms, 0)} ms)`;
    document.getElementById("hw-sent").textContent = live && live.stats ? live.stats.sent : "—";
    document.getElementById("hw-limited").textContent = live && live.stats ? live.stats.limited : "—";
  }

  function show(sessions) {
    const s = sessions.length ? sessions[0] : null;
    current = s ? s.job.id : null;
    const live = s ? s.live : null;
    document.getElementById("hw-job").textContent = s ? `#${s.job.id} (${s.job.state})` : "none";
    document.getElementById("hw-status").textContent = live ? live.status : (s ? s.job.state : "—");
    document.getElementById("hw-log").textContent = s ? s.log : "—";
    if (s) last = s.job.id;
    const replay = document.getElementById("hw-replay");
    replay.hidden = last === null;
    if (last !== null) replay.href = `/replay/sessions/${last}`;
    const runLink = document.getElementById("hw-run");
    runLink.hidden = !(live && live.run_id);
    if (live && live.run_id) runLink.href = `/evaluation/${live.run_id}`;
    const url = live && live.url;
    document.getElementById("hw-view").hidden = !url;
    if (url) embedViser(frame, url); else unembedViser(frame);
    startBtn.disabled = !!s;
    estopBtn.disabled = !s;
    showDevices(live);
  }

  const notice = sessionNotice((s) => (s.live || {}).status,
    (id) => api("GET", `/api/hardware/sessions/${id}`));
  const refresh = async () => {
    const sessions = await api("GET", "/api/hardware/sessions");
    show(sessions);
    await notice.follow(sessions);
  };

  document.getElementById("hw-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const simulated = document.getElementById("hw-sim").checked;
    const params = {
      mode: mode.value, lcm_url: simulated ? "" : field("hw-url").trim(),
      suffix_left: field("hw-left"), suffix_right: field("hw-right"), simulated,
      world: field("hw-world"), status_timeout_ms: numberField("hw-timeout"),
      velocity_scale: numberField("hw-vscale"),
    };
    if (mode.value === "teleop") {
      Object.assign(params, { dataset_name: field("hw-dataset"), deadman_ms: numberField("hw-deadman") });
    } else if (mode.value === "rollout") {
      const policy = optionalNumber("hw-policy");
      Object.assign(params, {
        policy_id: policy, baseline: policy === undefined ? "scripted" : undefined,
        n_trials: numberField("hw-trials"), seed: numberField("hw-seed"),
        trial_time_s: numberField("hw-trial-time"), trial_pause_s: numberField("hw-pause"),
      });
    }
    const job = await launchJob("hardware_session", params);
    if (job) { notice.start(job.id); await refresh(); }
  });

  estopBtn.addEventListener("click", async () => {
    if (current === null) return;
    try {
      await api("POST", `/api/hardware/sessions/${current}/estop`);
      showNotice(`E-stop sent to session ${current}`, "info");
    } catch (err) { showNotice(`E-stop failed: ${err.message}`); }
    await refresh();
  });

  // the page keeps its session alive (job.js); the worker holds the arms and ends a session
  // whose page went away, so a closed dashboard never leaves the cell running unattended
  keepSessionAlive(() => current);
  poll(refresh, { intervalMs: 500 });
});
