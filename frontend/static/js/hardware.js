// Hardware page: start the worker's hardware_session job, show the connector's live state
// (devices, rates, watchdog, e-stop), and the e-stop button (POST .../estop).
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  const startBtn = document.getElementById("hw-start");
  const estopBtn = document.getElementById("hw-estop");
  const rows = document.querySelector("#hw-devices tbody");
  let current = null;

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
    startBtn.disabled = !!s;
    estopBtn.disabled = !s;
    showDevices(live);
  }
  const refresh = async () => show(await api("GET", "/api/hardware/sessions"));

  document.getElementById("hw-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const simulated = document.getElementById("hw-sim").checked;
    const job = await launchJob("hardware_session", {
      lcm_url: simulated ? "" : field("hw-url").trim(), suffix_left: field("hw-left"),
      suffix_right: field("hw-right"), simulated, world: field("hw-world"),
      status_timeout_ms: numberField("hw-timeout"), velocity_scale: numberField("hw-vscale"),
    });
    if (job) await refresh();
  });

  estopBtn.addEventListener("click", async () => {
    if (current === null) return;
    try {
      await api("POST", `/api/hardware/sessions/${current}/estop`);
      showNotice(`E-stop sent to session ${current}`, "info");
    } catch (err) { showNotice(`E-stop failed: ${err.message}`); }
    await refresh();
  });

  poll(refresh, { intervalMs: 500 });
});
