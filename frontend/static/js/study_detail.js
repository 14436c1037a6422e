// Study page: the grid of cells x stages kept live through the job component's `poll`; cancel
// and resume; as cells finish, the report's figures (plotly JSON from the server) and tables.
// Every number shown comes from /api/studies/{id}/report.json or figures.json: none is
// computed here.
"use strict";

const STUDY_FINISHED = ["succeeded", "failed", "cancelled"];
const STAGE_PAGES = {  // stage -> [status field, page, link label]
  dataset: ["dataset_id", "/datasets/", "dataset"],
  train: ["policy_id", "/training/", "policy"],
  evaluate: ["run_id", "/evaluation/", "run"],
};

function fmt(x, digits = 3) { return x === null || x === undefined ? "—" : Number(x).toFixed(digits); }
function interval(w) { return `[${fmt((w || {}).low)}, ${fmt((w || {}).high)}]`; }
function rate(c, key) { return `${fmt(c[`${key}_rate`])} ${interval(c[`${key}_wilson`])}`; }
function dist(d) { return `${fmt(d.mean)} ± ${fmt(d.std)} (${fmt(d.median)})`; }
function cellKey(c) { return c.key || `${c.size}/${c.level}/s${c.train_seed}`; }
function cellHead(c) {
  return `<td>${c.size}</td><td>${escapeHtml(c.level)}</td><td>${c.train_seed}</td><td>${escapeHtml(c.execution || "plain")}</td>`;
}
// |f_int| (N): the carry mean; the median / max of the per-trial peaks.
function force(c) {
  const f = c.force || {};
  return f.n_knots ? `${fmt(f.mean, 2)}; ${fmt(f.peak_median, 1)} / ${fmt(f.peak_max, 1)}` : "—";
}
// A run labelled by hand (hardware rollout): its badge from the report, "" otherwise.
function handBadge(c) {
  const m = c.hand_labelled;
  return m ? ` <span class="hand-label-badge" style="border:1px solid var(--line);border-radius:9px;padding:0 6px;font-size:12px;white-space:nowrap">${escapeHtml(m.badge)}</span>` : "";
}
// Under the outcome table: per hand-labelled cell with unlabelled trials, the report's note
// that its success counts only the labelled ones.
function showHandNotes(cells) {
  const notes = cells.filter((c) => c.hand_labelled && c.hand_labelled.note);
  const el = document.getElementById("hand-label-notes");
  el.innerHTML = notes.map((c) => `<li data-cell="${escapeHtml(cellKey(c))}">${escapeHtml(cellKey(c))} (run ${c.run_id}): ${escapeHtml(c.hand_labelled.note)}</li>`).join("");
  el.hidden = !notes.length;
}
function rows(list, render) { return list.map((x) => `<tr>${render(x)}</tr>`).join(""); }

function showStage(td, state, href, label) {
  const st = td.querySelector(".stage-state");
  st.textContent = state || "waiting";
  st.className = `stage-state state ${state || "waiting"}`;
  const a = td.querySelector(".stage-link");
  a.hidden = !href;
  if (href) { a.href = href; a.textContent = label; }
}

// The dataset stage of a cell: its subset once drawn, "short" when it came up short, else
// the state of the study's subset job.
function datasetState(cell, status) {
  if (cell.dataset_id) return "succeeded";
  return cell.state === "short" ? "short" : status.setup.subsets;
}

function showGrid(status) {
  const state = document.getElementById("study-state");
  state.textContent = status.state;
  state.className = `state ${status.state}`;
  // nothing to cancel once the study has ended; nothing to resume once every job succeeded
  const cancel = document.getElementById("study-cancel");
  const resume = document.getElementById("study-resume");
  cancel.disabled = STUDY_FINISHED.includes(status.state);
  cancel.title = cancel.disabled ? `the study has ${status.state}` : "cancel every queued or running job";
  resume.disabled = status.state === "succeeded";
  resume.title = resume.disabled ? "every job succeeded: nothing to resume"
    : "queue again what failed, was cancelled or blocked; finished work is reused";
  document.getElementById("job-counts").textContent =
    "jobs: " + Object.entries(status.jobs).map(([k, n]) => `${n} ${k}`).join(", ");
  for (const [node, st] of Object.entries(status.setup)) {
    const tr = document.querySelector(`#setup-table tr[data-node="${node}"]`);
    if (!tr) continue;
    showStage(tr.querySelector(".stage"), st, null, "");
    const link = tr.querySelector(".level-link");
    const ds = node === "source" ? status.source_dataset_id : status.levels[node.replace(/^level\//, "")];
    if (link && ds) { link.hidden = false; link.href = `/datasets/${ds}`; link.textContent = `dataset ${ds}`; }
  }
  for (const c of status.cells) {
    const tr = document.querySelector(`#grid tr[data-cell="${cellKey(c)}"]`);
    if (!tr) continue;
    showJob(tr, { state: c.state, progress: c.progress, message: c.reason || "" });
    for (const td of tr.querySelectorAll(".stage")) {
      const stage = td.dataset.stage;
      if (stage === "analyze") {
        const done = c.stages.analyze === "succeeded" && c.run_id;
        showStage(td, c.stages.analyze, done ? `/evaluation/${c.run_id}#analysis-panel` : null, "curvature");
        continue;
      }
      const [key, page, label] = STAGE_PAGES[stage];
      const state = stage === "dataset" ? datasetState(c, status) : c.stages[stage];
      showStage(td, state, c[key] ? `${page}${c[key]}` : null, `${label} ${c[key]}`);
    }
  }
}

function showFigures(figs, nDone) {
  const el = document.getElementById("fig3");
  if (nDone === 0) return;
  Plotly.react(el, figs.fig3.data, figs.fig3.layout, { responsive: true });
  el.dataset.cells = String(nDone);
  if (!document.getElementById("curvature-panel").hidden && figs.js.data.some((t) => (t.y || []).length)) {
    Plotly.react("js-plot", figs.js.data, figs.js.layout, { responsive: true });
  }
}

function showTables(report) {
  const done = report.cells.filter((c) => c.n_trials);
  document.querySelector("#outcomes-table tbody").innerHTML = rows(done, (c) => cellHead(c)
    + `<td class="trials">${c.n_trials}${handBadge(c)}</td><td>${["I", "II", "III", "IV"].map((o) => c.outcomes[o]).join("/")}</td>`
    + `<td>${rate(c, "binary_success")}</td><td>${rate(c, "full_success")}</td>`);
  showHandNotes(report.cells);
  document.querySelector("#table1 tbody").innerHTML = rows(
    Object.entries(report.table1).filter(([, v]) => v), ([lv, v]) => `<td>${escapeHtml(lv)}</td>`
    + `<td>${v.episodes}</td><td>${fmt(v.pos_err_cm)} ± ${fmt(v.pos_err_cm_std)}</td>`
    + `<td>${fmt(v.rot_err_deg)} ± ${fmt(v.rot_err_deg_std)}</td>`
    + `<td>${fmt(v.measured_pos_err_cm)}</td><td>${fmt(v.measured_rot_err_deg)}</td>`);
  document.querySelector("#table2 tbody").innerHTML = rows(done.filter((c) => c.knot_pos_cm),
    (c) => cellHead(c) + `<td class="binary">${rate(c, "binary_success")}${handBadge(c)}</td><td>${dist(c.knot_pos_cm)}</td><td>${dist(c.knot_rot_deg)}</td>`
      + `<td>${fmt((c.command_pos_cm || {}).mean, 4)} / ${fmt((c.command_pos_cm || {}).max)}</td><td class="force">${force(c)}</td>`);
  const corr = (c, k) => { const v = c.curvature[k] || {}; return `<td>${fmt(v.statistic)} ${interval(v)}</td>`; };
  const js = (c, k) => { const v = c.curvature[k] || {}; return `<td>${fmt(v.js, 4)} (${fmt(v.pvalue)})</td>`; };
  const analysed = done.filter((c) => c.curvature && Object.keys(c.curvature).length);
  document.querySelector("#curv-table tbody").innerHTML = rows(analysed, (c) => cellHead(c)
    + ["pos_err.pearson", "pos_err.spearman", "rot_err.pearson", "rot_err.spearman"].map((k) => corr(c, k)).join("")
    + js(c, "js.K_mean") + js(c, "js.K_max"));
  const pooled = report.pooled_correlation;
  const spread = (k) => { const s = pooled[k] || {}; return `<td>${s.n ? `${fmt(s.mean)} ± ${fmt(s.std)}` : "—"}</td>`; };
  document.querySelector("#curv-table tfoot").innerHTML = pooled.n_policies
    ? `<tr class="summary-row"><th colspan="4">mean ± std, ${pooled.n_policies} policies${report.executions.length > 1 ? ` (${escapeHtml(report.executions[0])})` : ""}</th>`
      + ["pos_err.pearson", "pos_err.spearman", "rot_err.pearson", "rot_err.spearman", "js.K_mean", "js.K_max"].map(spread).join("")
      + "</tr>" : "";
  showGlm(report.glm);
}

function showGlm(glm) {
  const ok = glm.status === "ok";
  document.getElementById("glm-status").textContent = ok
    ? `${glm.n_cells} cells, deviance ${fmt(glm.deviance)}${glm.converged ? "" : " (not converged)"}`
    : `GLM: ${glm.status} (${glm.n_cells} finished cells)`;
  document.getElementById("glm-table").hidden = !ok;
  document.querySelector("#glm-table tbody").innerHTML = ok ? rows(Object.entries(glm.coefficients),
    ([name, v]) => `<td>${escapeHtml(name)}</td><td>${fmt(v.estimate)}</td><td>${interval(v)}</td><td>${fmt(v.p_value, 4)}</td>`) : "";
  document.getElementById("glm-claims").innerHTML = ok ? Object.entries(glm.claims)
    .map(([claim, verdict]) => `<li data-claim="${escapeHtml(claim)}">${escapeHtml(claim)}: <b>${escapeHtml(verdict)}</b></li>`).join("") : "";
}

document.addEventListener("DOMContentLoaded", () => {
  const base = `/api/studies/${pageData().studyId}`;
  let shown = "";  // what the report was last drawn from: a report changes only when this does
  let watch = null;

  async function refreshReport(status) {
    const sig = JSON.stringify([status.state, status.setup, status.cells.map((c) => [c.run_id, c.stages])]);
    if (sig === shown) return;
    const [report, figs] = await Promise.all([api("GET", `${base}/report.json`), api("GET", `${base}/figures.json`)]);
    shown = sig;
    showTables(report);
    showFigures(figs, report.cells.filter((c) => c.n_trials).length);
  }

  function follow() {
    if (watch) watch.stop();
    watch = poll(() => api("GET", base), {
      intervalMs: 2000,
      onValue: async (status) => { showGrid(status); await refreshReport(status); },
      done: (st) => STUDY_FINISHED.includes(st.state) && !st.jobs.running && !st.jobs.queued,
    });
  }

  document.getElementById("study-cancel").addEventListener("click", async () => {
    try { showGrid(await api("POST", `${base}/cancel`)); showNotice("Study cancelled", "info"); }
    catch (err) { showNotice(`Could not cancel: ${err.message}`); }
  });
  document.getElementById("study-resume").addEventListener("click", async () => {
    try {
      const sub = await api("POST", `${base}/resume`);
      showNotice(`Resumed: ${sub.created_jobs} jobs queued, ${sub.reused_jobs} reused`, "info");
      follow();
    } catch (err) { showNotice(`Could not resume: ${err.message}`); }
  });
  follow();
});
