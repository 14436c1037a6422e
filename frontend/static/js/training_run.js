// Training run page: the training job (progress, state, cancel), the loss curves, checkpoints.
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  const { policyId, jobId } = pageData();
  let plotted = -1;

  async function refreshCurves() {
    let c;
    try { c = await api("GET", `/api/policies/${policyId}/curves`); }
    catch (err) { showNotice(err.message); return; }
    document.getElementById("ckpt-list").innerHTML = c.checkpoints.map((n) => `<li>${escapeHtml(n)}</li>`).join("");
    if (c.rows.length === plotted) return;
    plotted = c.rows.length;
    const tr = c.rows.filter((r) => r.loss !== undefined), va = c.rows.filter((r) => r.val_loss !== undefined);
    Plotly.react("loss-plot", [
      { x: tr.map((r) => r.step), y: tr.map((r) => r.loss), name: "train loss", mode: "lines" },
      { x: va.map((r) => r.step), y: va.map((r) => r.val_loss), name: "val loss (EMA)", mode: "lines+markers" },
    ], { margin: { t: 10, r: 20, l: 60, b: 40 }, xaxis: { title: { text: "step" } },
         yaxis: { title: { text: "MSE (noise)" }, type: "log" } }, { responsive: true });
    document.getElementById("loss-plot").setAttribute("data-points", String(tr.length));
  }

  if (!jobId) { refreshCurves(); return; }
  const view = document.getElementById("run-job");
  const show = async (job) => { await refreshCurves(); showJob(view, job); };
  watchJob(jobId, { name: "Training", onUpdate: show });
  document.getElementById("run-cancel").addEventListener("click", () => cancelJob(jobId));
});
