// Datasets page: launch generate/perturb/import jobs, show their progress, reload when one
// succeeds (a warning in its result survives the reload as the page notice); delete a dataset.
"use strict";

const CARRIED_NOTICE = "clab-datasets-notice";

document.addEventListener("DOMContentLoaded", () => {
  const body = document.getElementById("dataset-jobs-body");
  const carried = JSON.parse(sessionStorage.getItem(CARRIED_NOTICE) || "null");
  if (carried) { sessionStorage.removeItem(CARRIED_NOTICE); showNotice(carried.text, carried.kind); }
  const carry = (text, kind) => sessionStorage.setItem(CARRIED_NOTICE, JSON.stringify({ text, kind }));

  async function launch(kind, params) {
    const job = await launchJob(kind, params);
    if (!job) return;
    watchInTable(body, job, {
      onDone: (j) => {
        if (j.state !== "succeeded") return;
        const warning = (j.result || {}).warning;
        if (warning) carry(`Job ${j.id} (${j.kind}): ${warning}`, "warning");
        window.location.reload();
      },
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

  const perturb = document.getElementById("perturb-form");
  if (perturb) {
    const source = document.getElementById("pert-source");
    source.addEventListener("change", () => {
      const opt = source.selectedOptions[0];
      document.getElementById("pert-world").textContent = opt ? opt.dataset.world : "";
    });
    perturb.addEventListener("submit", (ev) => {
      ev.preventDefault();
      launch("perturb_dataset", {
        source_dataset_id: numberField("pert-source"), name: field("pert-name"),
        eta: numberField("pert-eta"), seed: numberField("pert-seed"), arm: field("pert-arm"),
      });
    });
  }

  document.getElementById("import-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    launch("import_lerobot", {
      source: field("imp-source").trim(), name: field("imp-name"), world: field("imp-world"),
    });
  });

  document.getElementById("datasets-table").addEventListener("click", async (ev) => {
    if (!ev.target.classList.contains("ds-delete")) return;
    const row = ev.target.closest("tr[data-dataset-id]");
    const { datasetId, datasetName } = row.dataset;
    if (!window.confirm(`Delete dataset ${datasetId} “${datasetName}” and its episodes?`)) return;
    try {
      await api("DELETE", `/api/datasets/${datasetId}?confirm=true`);
      carry(`Dataset ${datasetId} “${datasetName}” deleted`, "info");
      window.location.reload();
    } catch (err) { showNotice(`Could not delete dataset ${datasetId}: ${err.message}`); }
  });
});
