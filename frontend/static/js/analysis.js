// Curvature analysis of an evaluation run: scatter, per-outcome KDEs with JS, tables. A run
// with no held knot points, or without two comparable outcome groups, says so in words.
"use strict";

function fmtNum(x, d = 3) { return x === null || x === undefined ? "—" : Number(x).toFixed(d); }
function fmtP(p) { return p === null || p === undefined ? "—" : (p < 1e-4 ? p.toExponential(1) : p.toFixed(4)); }

function coefCell(c) { return c ? `${fmtNum(c.statistic)} (${fmtP(c.pvalue)})` : "—"; }
function ciCell(b) { return b ? `[${fmtNum(b.low)}, ${fmtNum(b.high)}]` : "—"; }

// Why the JS divergence of one statistic is undefined, in words.
function jsUndefined(d, label) {
  const g = d.group_sizes || {};
  const sizes = `I ${g.I || 0}, II ${g.II || 0}, III ${g.III || 0}`;
  return `No JS divergence of the ${label} curvature: it compares the outcome groups I, II and III, `
    + `and this run has no comparable groups (rollouts with held knots per group: ${sizes})`
    + (d.reason ? ` — ${d.reason}.` : ".");
}

// A plot div that says in words why it has no plot takes the words' height, not the plot's
// (its inline height is the plot's, which left blank blocks); a later plot gets it back.
function fitHeight(id, empty) {
  const node = document.getElementById(id);
  if (node.dataset.plotHeight === undefined) node.dataset.plotHeight = node.style.height;
  node.style.height = empty ? "auto" : node.dataset.plotHeight;
}

function drawAnalysis(a) {
  const empty = { pearson: {}, spearman: {}, bootstrap: {}, n_rollouts: 0 };
  const cp = (a.correlation || {}).pos_err || empty, cr = (a.correlation || {}).rot_err || empty;
  cp.pearson = cp.pearson || {}; cp.spearman = cp.spearman || {}; cr.pearson = cr.pearson || {}; cr.spearman = cr.spearman || {};
  const sc = a.scatter || {};
  fitHeight("scatter-pos", !a.n_pairs || !(sc.K || []).length);
  if (!a.n_pairs || !(sc.K || []).length) {
    sayInstead("scatter-pos", `No error–curvature scatter: the run has no knot points predicted while both grippers held the box (${a.n_rollouts} rollouts).`);
  } else Plotly.newPlot("scatter-pos", [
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
    const d = (a.divergence || {})[stat] || {};
    fitHeight(el, d.js === null || d.js === undefined || !d.curves);
    if (d.js === null || d.js === undefined || !d.curves) { sayInstead(el, jsUndefined(d, label)); continue; }
    const traces = ["I", "II", "III"].map((o) => ({ x: d.curves.x, y: d.curves[o], mode: "lines",
      name: `${o} (n=${d.group_sizes[o]})`, line: { color: colors[o] } }));
    const js = `${fmtNum(d.js, 4)} nats, p=${fmtP(d.pvalue)}`;
    Plotly.newPlot(el, traces, { title: { text: `${label} curvature per rollout — JS ${js}`, font: { size: 12 } },
      xaxis: { title: { text: `rollout ${label} K` } }, yaxis: { title: { text: "density" } },
      margin: { t: 40, r: 20, l: 50, b: 50 } }, { responsive: true });
  }
  document.querySelector("#analysis-table tbody").innerHTML = [["position", cp], ["orientation", cr]].map(([n, c]) =>
    `<tr><td>${n}</td><td>${coefCell(c.pearson)}</td><td>${ciCell((c.bootstrap || {}).pearson)}</td><td>${coefCell(c.spearman)}</td><td>${ciCell((c.bootstrap || {}).spearman)}</td><td>${a.n_pairs}</td><td>${c.n_rollouts}</td></tr>`).join("");
  document.querySelector("#js-table tbody").innerHTML = ["K_mean", "K_max"].map((k) => {
    const d = (a.divergence || {})[k] || {}, g = d.group_sizes || {};
    return `<tr><td>${k}</td><td>${fmtNum(d.js, 4)}</td><td>${fmtP(d.pvalue)}</td><td>${d.integration_error === undefined ? "—" : Number(d.integration_error).toExponential(1)}</td><td>${g.I || 0}/${g.II || 0}/${g.III || 0}</td></tr>`;
  }).join("");
  document.getElementById("analysis-body").hidden = false;
  document.getElementById("analysis-status").textContent = `${a.n_rollouts} rollouts, ${a.n_pairs} held knot points (KDE scale: ${((a.divergence || {}).K_mean || {}).scale || "—"}).`;
}

// The run page's curvature panel: draw the stored analysis; the button runs one and draws it.
function analysisPanel(run) {
  if (run.summary.analysis) drawAnalysis(run.summary.analysis);
  const status = document.getElementById("analysis-status");
  const jobView = document.getElementById("analysis-job");
  document.getElementById("analyze-btn").addEventListener("click", async () => {
    const job = await launchJob("analyze_run", { run_id: run.id });
    if (!job) return;
    status.textContent = `analysis job ${job.id} queued…`;
    watchJob(job.id, {
      name: "Analysis",
      onUpdate: (j) => {
        jobView.hidden = false;
        showJob(jobView, j);
        status.textContent = `analysis job ${j.id}: ${j.state} ${j.message || ""}`;
      },
      onDone: async (j) => {
        if (j.state === "succeeded") drawAnalysis((await api("GET", `/api/evals/${run.id}`)).summary.analysis);
      },
    });
  });
}
