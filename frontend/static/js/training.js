// Training page: launch a training job and open its policy's page once the worker creates it.
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  document.getElementById("train-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    let overrides;
    try { overrides = JSON.parse(field("train-overrides") || "{}"); }
    catch (err) { showNotice(`Overrides are not valid JSON: ${err.message}`); return; }
    const job = await launchJob("train_policy", {
      dataset_id: numberField("train-dataset"), preset: field("train-preset"),
      name: field("train-name"), overrides,
    });
    if (!job) return;
    const watch = watchJob(job.id, {
      name: "Training",
      intervalMs: 500,
      onUpdate: async () => {   // the worker creates the policy row when the job starts
        const mine = (await api("GET", "/api/policies")).find((p) => p.job_id === job.id);
        if (mine) { watch.stop(); window.location.href = `/training/${mine.id}`; }
      },
    });
  });
});
