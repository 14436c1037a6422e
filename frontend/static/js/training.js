// Training page: launch a training job and open its policy's page once the worker creates it.
// The dataset choice shows episode counts; an empty dataset stays listed but cannot be picked.
"use strict";

async function labelDatasets() {
  const sel = document.getElementById("train-dataset");
  let rows;
  try { rows = await api("GET", "/api/datasets"); } catch (err) { showNotice(err.message); return; }
  const counts = new Map(rows.map((d) => [String(d.id), d.n_episodes]));
  for (const opt of sel.options) {
    const n = counts.get(opt.value);
    if (n === undefined) continue;
    opt.dataset.episodes = String(n);
    opt.textContent = `${opt.textContent} · ${n === 0 ? "(empty)" : `${n} episode${n === 1 ? "" : "s"}`}`;
    opt.disabled = n === 0;
  }
  if (sel.selectedOptions[0] && sel.selectedOptions[0].disabled) {
    const usable = [...sel.options].find((o) => !o.disabled);
    sel.value = usable ? usable.value : "";
  }
  sel.dataset.counted = "true";
}

document.addEventListener("DOMContentLoaded", () => {
  labelDatasets();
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
