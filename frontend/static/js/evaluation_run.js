// Evaluation run page: outcome bar, error row and histograms, the curvature panel.
"use strict";

document.addEventListener("DOMContentLoaded", async () => {
  let run;
  try { run = await api("GET", `/api/evals/${pageData().runId}`); }
  catch (err) { showNotice(err.message); return; }
  showRunPlots([run], "success-bar", "#error-table tbody");
  analysisPanel(run);
});
