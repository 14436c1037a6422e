// Comparison page: outcome bars, error rows and histograms of the selected runs. The curvature
// table and its across-policy summary are rendered by the server (control/comparison.py).
"use strict";

document.addEventListener("DOMContentLoaded", async () => {
  try {
    const runs = await api("GET", `/api/evals?runs=${encodeURIComponent(pageData().runIds)}`);
    if (!runs.length) { showNotice("No such runs"); return; }
    runs.sort((a, b) => a.id - b.id);
    showRunPlots(runs, "success-bars", "#compare-table tbody");
  } catch (err) { showNotice(err.message); }
});
