// Curvature analysis of an evaluation run: scatter, per-outcome KDEs with JS, tables.
"use strict";

function fmtNum(x, d = 3) { return x === null || x === undefined ? "—" : Number(x).toFixed(d); }
function fmtP(p) { return p === null || p === undefined ? "—" : (p < 1e-4 ? p.toExponential(1) : p.toFixed(4)); }

function coefCell(c) { return c ? `${fmtNum(c.statistic)} (${fmtP(c.pvalue)})` : "—"; }
function ciCell(b) { return b ? `[${fmtNum(b.low)}, ${fmtNum(b.high)}]` : "—"; }

function drawAnalysis(a) {
  const cp = a.correlation.pos_err, cr = a.correlation.rot_err;
  Plotly.newPlot("scatter-pos", [
    { x: a.scatter.K, y: a.scatter.pos_cm, mode: "markers", type: "scattergl", name: "position (cm)",
      marker: { size: 3, opacity: 0.4, color: "#2f6fdf" } },
    { x: a.scatter.K, y: a.scatter.rot_deg, mode: "markers", type: "scattergl", name: "orientation (deg)",
      marker: { size: 3, opacity: 0.4, color: "#e8812b" }, yaxis: "y2" },
  ], {
    title: { text: `error vs Kretschmann scalar — position: Pearson ${fmtNum(cp.pearson.statistic)}, Spearman ${fmtNum(cp.spearman.statistic)}; orientation: Pearson ${fmtNum(cr.pearson.statistic)}, Spearman ${fmtNum(cr.spearman.statistic)}`, font: { size: 12 } },
    xaxis: { title: { text: "K (rad⁻⁴)" }, type: "log" }, yaxis: { title: { text: "position error (cm)" } },
    yaxis2: { title: { text: "orientation error (deg)" }, overlaying: "y", side: "right" },
    margin: { t: 40, r: 60, l: 60, b: 50 }, legend: { orientation: "h" },
  }, { responsive: true });
  const colors = { I: "#2e9e4f", II: "#e0b020", III: "#e8812b" };
  for (const [stat, el, label] of [["K_mean", "kde-mean", "mean"], ["K_max", "kde-max", "max"]]) {
    const d = a.divergence[stat];
    const traces = d.curves ? ["I", "II", "III"].map((o) => ({ x: d.curves.x, y: d.curves[o], mode: "lines",
      name: `${o} (n=${d.group_sizes[o]})`, line: { color: colors[o] } })) : [];
    const js = d.js === null || d.js === undefined ? "undefined" : `${fmtNum(d.js, 4)} nats, p=${fmtP(d.pvalue)}`;
    Plotly.newPlot(el, traces, { title: { text: `${label} curvature per rollout — JS ${js}`, font: { size: 12 } },
      xaxis: { title: { text: `rollout ${label} K` } }, yaxis: { title: { text: "density" } },
      margin: { t: 40, r: 20, l: 50, b: 50 } }, { responsive: true });
  }
  document.querySelector("#analysis-table tbody").innerHTML = [["position", cp], ["orientation", cr]].map(([n, c]) =>
    `<tr><td>${n}</td><td>${coefCell(c.pearson)}</td><td>${ciCell(c.bootstrap.pearson)}</td><td>${coefCell(c.spearman)}</td><td>${ciCell(c.bootstrap.spearman)}</td><td>${a.n_pairs}</td><td>${c.n_rollouts}</td></tr>`).join("");
  document.querySelector("#js-table tbody").innerHTML = ["K_mean", "K_max"].map((k) => {
    const d = a.divergence[k], g = d.group_sizes || {};
    return `<tr><td>${k}</td><td>${fmtNum(d.js, 4)}</td><td>${fmtP(d.pvalue)}</td><td>${d.integration_error === undefined ? "—" : Number(d.integration_error).toExponential(1)}</td><td>${g.I || 0}/${g.II || 0}/${g.III || 0}</td></tr>`;
  }).join("");
  document.getElementById("analysis-body").hidden = false;
  document.getElementById("analysis-status").textContent = `${a.n_rollouts} rollouts, ${a.n_pairs} held knot points (KDE scale: ${a.divergence.K_mean.scale}).`;
}

async function renderAnalysisPanel(runId) {
  const run = await api("GET", `/api/evals/${runId}`);
  if (run.summary.analysis) drawAnalysis(run.summary.analysis);
  document.getElementById("analyze-btn").addEventListener("click", async () => {
    try {
      const job = await api("POST", "/api/jobs", { kind: "analyze_run", params: { run_id: runId } });
      document.getElementById("analysis-status").textContent = `analysis job ${job.id} queued…`;
      const poll = async () => {
        const j = await api("GET", `/api/jobs/${job.id}`);
        document.getElementById("analysis-status").textContent = `analysis job ${job.id}: ${j.state} ${j.message || ""}`;
        if (j.state === "succeeded") { const r = await api("GET", `/api/evals/${runId}`); drawAnalysis(r.summary.analysis); return; }
        if (j.state === "failed") { showNotice(`Analysis failed: ${(j.error || "").trim().split("\n").pop()}`); return; }
        setTimeout(poll, 1000);
      };
      poll();
    } catch (err) { showNotice(`Could not analyse: ${err.message}`); }
  });
}

// Across policies: each coefficient as mean ± sample std and range (the study's summary).
function curvatureTable(runs) {
  const done = runs.filter((r) => r.summary.analysis);
  const get = (a, err, coef) => a.correlation[err][coef].statistic;
  const cols = [["pos_err", "pearson"], ["pos_err", "spearman"], ["rot_err", "pearson"], ["rot_err", "spearman"]];
  document.querySelector("#curv-table tbody").innerHTML = done.map((r) => {
    const a = r.summary.analysis;
    return `<tr data-run-id="${r.id}"><td>${escapeHtml(runLabel(r))}</td>${cols.map(([e, c]) => `<td>${fmtNum(get(a, e, c))}</td>`).join("")}
      <td>${fmtNum(a.divergence.K_mean.js, 4)}</td><td>${fmtNum(a.divergence.K_max.js, 4)}</td></tr>`;
  }).join("");
  if (done.length < 2) return;
  const cell = (vals) => {
    const v = vals.filter((x) => x !== null && x !== undefined);
    if (!v.length) return "<td>—</td>";
    const m = v.reduce((s, x) => s + x, 0) / v.length;
    const sd = v.length > 1 ? Math.sqrt(v.reduce((s, x) => s + (x - m) ** 2, 0) / (v.length - 1)) : 0;
    return `<td>${fmtNum(m)} ± ${fmtNum(sd)} (${fmtNum(Math.min(...v))} to ${fmtNum(Math.max(...v))})</td>`;
  };
  document.querySelector("#curv-table tfoot").innerHTML = `<tr class="summary-row"><th>mean ± std (range), ${done.length} policies</th>${cols.map(([e, c]) => cell(done.map((r) => get(r.summary.analysis, e, c)))).join("")}
    ${cell(done.map((r) => r.summary.analysis.divergence.K_mean.js))}${cell(done.map((r) => r.summary.analysis.divergence.K_max.js))}</tr>`;
}
