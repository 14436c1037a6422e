// Datasets page: launch generate/perturb jobs, show their progress, reload when one succeeds.
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  const body = document.getElementById("dataset-jobs-body");

  async function launch(kind, params) {
    const job = await launchJob(kind, params);
    if (!job) return;
    watchInTable(body, job, {
      onDone: (j) => { if (j.state === "succeeded") window.location.reload(); },
    });
  }

  document.getElementById("generate-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    launch("generate_demos", {
      name: field("gen-name"), n_episodes: numberField("gen-n"), seed: numberField("gen-seed"),
      distribution: field("gen-dist"), obs_mode: field("gen-mode"),
      image_size: numberField("gen-size"), processes: numberField("gen-procs"),
      world: field("gen-world"), grip_force_n: optionalNumber("gen-grip"),
    });
  });

  document.getElementById("perturb-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    launch("perturb_dataset", {
      source_dataset_id: numberField("pert-source"), name: field("pert-name"),
      eta: numberField("pert-eta"), seed: numberField("pert-seed"), arm: field("pert-arm"),
    });
  });
});
