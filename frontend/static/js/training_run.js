// Training run page: the training job (progress, state, cancel while it runs), the run summary
// (config, dataset, world, wall-clock, checkpoint download, "evaluate"), loss and LR curves.
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  const { policyId, jobId } = pageData();
  const $ = (id) => document.getElementById(id);
  let plotted = -1;

  const fillRows = (tableId, rows) => {
    $(tableId).querySelector("tbody").innerHTML = rows.map((r) =>
      `<tr data-key="${escapeHtml(r.key)}"><th>${escapeHtml(r.label)}</th><td>${r.html || escapeHtml(r.value)}</td></tr>`).join("");
  };

  // A plot, or the sentence saying why there is none (never an empty pair of axes).
  const plotOrSay = (plotId, noteId, traces, yaxis, emptyText) => {
    const points = traces.reduce((n, t) => n + t.x.length, 0);
    $(noteId).hidden = points > 0;
    $(noteId).textContent = points > 0 ? "" : emptyText;
    $(plotId).hidden = points === 0;
    if (points > 0) {
      Plotly.react(plotId, traces, { margin: { t: 10, r: 20, l: 70, b: 40 }, xaxis: { title: { text: "step" } },
        yaxis, legend: { orientation: "h", y: 1.12 } }, { responsive: true });
    }
    $(plotId).setAttribute("data-points", String(traces[0].x.length));
  };

  // a log axis only when the values span a decade: within one, its labels collide
  const logScale = (ys) => {
    const pos = ys.filter((y) => y > 0);
    return pos.length && Math.max(...pos) / Math.min(...pos) >= 10 ? "log" : "linear";
  };

  async function refreshSummary() {
    let r;
    try { r = await api("GET", `/api/policies/${policyId}/run`); }
    catch (err) { showNotice(err.message); return null; }
    const data = [];
    if (r.dataset) {
      const ds = r.dataset;
      data.push({ key: "dataset", label: "dataset", value: ds.name,
        html: `<a id="config-dataset" href="/datasets/${ds.id}">${escapeHtml(ds.name)}</a> <span class="muted">(${escapeHtml(ds.kind)}, ${ds.n_episodes} episodes)</span>` });
      if ($("run-dataset-title")) $("run-dataset-title").textContent = ds.name;
    } else {
      data.push({ key: "dataset", label: "dataset", value: r.dataset_note });
    }
    data.push({ key: "world", label: "world", value: r.world });
    data.push({ key: "preset", label: "preset", value: r.preset });
    fillRows("config-data", data);
    fillRows("config-model", r.model);
    fillRows("config-train", r.training);
    $("run-timing").textContent = r.timing.text;
    const dl = $("run-download"), ev = $("run-evaluate");
    dl.hidden = !r.checkpoint_url;
    if (r.checkpoint_url) dl.href = r.checkpoint_url;
    ev.hidden = !r.evaluate_url;
    if (r.evaluate_url) ev.href = r.evaluate_url;
    $("run-actions-note").textContent = [r.checkpoint_url ? "" : r.checkpoint_note, r.evaluate_note]
      .filter(Boolean).join(" ");
    const cancel = $("run-cancel");
    if (r.terminal && cancel) cancel.remove();  // nothing left to cancel
    return r;
  }

  async function refreshCurves() {
    let c;
    try { c = await api("GET", `/api/policies/${policyId}/curves`); }
    catch (err) { showNotice(err.message); return; }
    $("ckpt-list").innerHTML = c.checkpoints.length
      ? c.checkpoints.map((n) => `<li>${escapeHtml(n)}</li>`).join("")
      : "<li class=\"muted\">No checkpoint saved yet.</li>";
    if (c.rows.length === plotted) return;
    plotted = c.rows.length;
    const tr = c.rows.filter((r) => r.loss !== undefined), va = c.rows.filter((r) => r.val_loss !== undefined);
    const noRows = c.job_state && !jobFinished({ state: c.job_state })
      ? "No loss logged yet: the first row comes after train.log_every steps."
      : "This run logged no loss rows.";
    plotOrSay("loss-plot", "loss-missing", [
      { x: tr.map((r) => r.step), y: tr.map((r) => r.loss), name: "train loss", mode: "lines" },
      { x: va.map((r) => r.step), y: va.map((r) => r.val_loss), name: "val loss (EMA)", mode: "lines+markers" },
    ], { title: { text: "MSE (noise)" }, type: logScale([...tr.map((r) => r.loss), ...va.map((r) => r.val_loss)]) }, noRows);
    const lr = c.rows.filter((r) => r.lr !== undefined);
    const lrMissing = c.rows.length && !lr.length
      ? "This run's metrics log has no learning rate: it was trained before the LR was recorded per step."
      : noRows.replace("loss", "learning rate");
    plotOrSay("lr-plot", "lr-missing", [
      { x: lr.map((r) => r.step), y: lr.map((r) => r.lr), name: "learning rate", mode: "lines" },
    ], { title: { text: "learning rate" }, exponentformat: "e" }, lrMissing);
  }

  if (!jobId) { refreshSummary(); refreshCurves(); return; }
  const view = $("run-job");
  const show = async (job) => {
    await refreshCurves();
    showJob(view, job);
    const cancel = $("run-cancel");
    if (cancel) cancel.hidden = jobFinished(job);
    await refreshSummary();  // timing, download and evaluate follow the job
  };
  watchJob(jobId, { name: "Training", onUpdate: show });
  $("run-cancel").addEventListener("click", () => cancelJob(jobId));
});
