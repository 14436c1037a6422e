// Evaluation run page: outcome bar, error row and histograms, the curvature panel, and one
// trial's time series when its row's "plot" is chosen.
"use strict";

document.addEventListener("DOMContentLoaded", async () => {
  let run;
  try { run = await api("GET", `/api/evals/${pageData().runId}`); }
  catch (err) { showNotice(err.message); return; }
  showRunPlots([run], "success-bar", "#error-table tbody");
  analysisPanel(run);
  for (const a of document.querySelectorAll("#trials-table .plot-link")) {
    a.addEventListener("click", async () => {
      try { await showTrial(run.id, a.dataset.index); }
      catch (err) { showNotice(err.message); }
    });
  }
});
