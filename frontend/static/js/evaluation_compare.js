// Comparison page: outcome bars, error rows and histograms of the selected runs, each named by
// its policy and execution option. The curvature table and its across-policy summary are
// rendered by the server (control/comparison.py); its rows get the same names here. A run
// labelled by hand (a hardware rollout, control/hand_labels.py) gets a badge with its stored
// counts of labelled and total trials, and, while some await a label, a note that its
// success counts only the labelled ones (the words of control/comparison.hand_label_mark).
"use strict";

// The run's hand-label mark from its stored params and hardware table; null when simulated.
function handLabelMark(run) {
  if (!(run.params || {}).labelled_by_hand) return null;
  const hw = run.summary.hardware || {};
  const labelled = hw.n_labelled ?? run.summary.n ?? 0;
  const trials = hw.n_trials ?? run.n_trials;
  const pending = Math.max(0, trials - labelled);
  return {
    badge: `hand-labelled (${labelled} of ${trials} labelled)`,
    note: pending ? `success counts only the ${labelled} labelled of its ${trials} trials (${pending} ${pending === 1 ? "awaits" : "await"} a label)` : null,
  };
}

function badgeNode(text) {
  const b = document.createElement("span");
  b.className = "hand-label-badge";
  b.style.cssText = "border:1px solid var(--line);border-radius:9px;padding:0 6px;margin-left:6px;font-size:12px;white-space:nowrap";
  b.textContent = text;
  return b;
}

function showHandLabels(runs) {
  const notes = [];
  for (const r of runs) {
    const mark = handLabelMark(r);
    if (!mark) continue;
    for (const sel of [`#compare-table tr[data-run-id="${r.id}"] td:first-child`,
      `#curv-table tr[data-run-id="${r.id}"] td:first-child`]) {
      const td = document.querySelector(sel);
      if (td) td.appendChild(badgeNode(mark.badge));
    }
    if (mark.note) notes.push(`<li data-run-id="${r.id}">${escapeHtml(runLabel(r))}: ${escapeHtml(mark.note)}</li>`);
  }
  const el = document.getElementById("hand-label-notes");
  el.innerHTML = notes.join("");
  el.hidden = !notes.length;
}

document.addEventListener("DOMContentLoaded", async () => {
  try {
    const runs = await api("GET", `/api/evals?runs=${encodeURIComponent(pageData().runIds)}`);
    if (!runs.length) { showNotice("No such runs"); return; }
    runs.sort((a, b) => a.id - b.id);
    showRunPlots(runs, "success-bars", "#compare-table tbody");
    // Plotly lays horizontal bar categories out bottom-up: reversed, the first run's bar is
    // on top, in the table's row order.
    await Plotly.relayout("success-bars", { "yaxis.autorange": "reversed" });
    for (const r of runs) {
      const cell = document.querySelector(`#curv-table tr[data-run-id="${r.id}"] .run-label`);
      if (cell) cell.textContent = runLabel(r);
    }
    showHandLabels(runs);
  } catch (err) { showNotice(err.message); }
});
