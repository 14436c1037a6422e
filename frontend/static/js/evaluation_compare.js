// Comparison page: outcome bars, error rows and histograms of the selected runs, each named by
// its policy and execution option. The curvature table and its across-policy summary are
// rendered by the server (control/comparison.py); its rows get the same names here.
"use strict";

document.addEventListener("DOMContentLoaded", async () => {
  try {
    const runs = await api("GET", `/api/evals?runs=${encodeURIComponent(pageData().runIds)}`);
    if (!runs.length) { showNotice("No such runs"); return; }
    runs.sort((a, b) => a.id - b.id);
    showRunPlots(runs, "success-bars", "#compare-table tbody");
    for (const r of runs) {
      const cell = document.querySelector(`#curv-table tr[data-run-id="${r.id}"] .run-label`);
      if (cell) cell.textContent = runLabel(r);
    }
  } catch (err) { showNotice(err.message); }
});
