// Evaluation page: launch an evaluation (open its run page when it succeeds), compare runs.
"use strict";

// The policy dropdown: `?policy_id=N` (the training page's "Evaluate" link) preselects N;
// a policy whose training did not succeed shows its state, one without a checkpoint is disabled.
function policyChoices() {
  const sel = document.getElementById("eval-policy");
  const wanted = new URLSearchParams(window.location.search).get("policy_id");
  if (wanted && [...sel.options].some((o) => o.value === wanted)) sel.value = wanted;
  api("GET", "/api/policies").then((policies) => {
    for (const p of policies) {
      const opt = [...sel.options].find((o) => o.value === String(p.id));
      if (!opt) continue;
      opt.dataset.state = p.job_state || "";
      const notes = [];
      if (p.job_state && p.job_state !== "succeeded") notes.push(p.job_state);
      if (!p.checkpoint_path) notes.push("no checkpoint");
      if (notes.length) opt.textContent = `${opt.textContent} (${notes.join(", ")})`;
      opt.disabled = !p.checkpoint_path;
    }
    sel.dataset.labelled = "true";
  }).catch((err) => showNotice(err.message));
}

document.addEventListener("DOMContentLoaded", () => {
  const body = document.getElementById("eval-jobs-body");
  const execution = document.getElementById("eval-execution");
  const showOptions = () => {
    for (const mode of ["project", "guide"]) {
      document.querySelectorAll(`.exec-${mode}`).forEach((el) => { el.hidden = execution.value !== mode; });
    }
  };
  execution.addEventListener("change", showOptions);
  showOptions();
  policyChoices();

  document.getElementById("eval-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const sel = field("eval-policy");
    const params = {
      n_trials: numberField("eval-trials"), seed: numberField("eval-seed"),
      processes: numberField("eval-procs"), max_duration_s: numberField("eval-limit"),
      world: field("eval-world") || undefined, grip_force_n: optionalNumber("eval-grip"),
      execution: field("eval-execution"),
    };
    if (params.execution === "project") {
      params.leader = field("eval-leader");
      params.project_interpolation = document.getElementById("eval-interp").checked;
    }
    if (params.execution === "guide") {
      params.guidance_scale = numberField("eval-gscale");
      params.guidance_schedule = field("eval-gsched");
    }
    if (sel === "scripted") params.baseline = "scripted"; else params.policy_id = Number(sel);
    const job = await launchJob("evaluate", params);
    if (!job) return;
    watchInTable(body, job, {
      name: "Evaluation",
      onDone: (j) => {
        if (j.state === "succeeded" && j.result && j.result.run_id) window.location.href = `/evaluation/${j.result.run_id}`;
      },
    });
  });

  document.getElementById("compare-form").addEventListener("submit", (ev) => {
    const ids = [...document.querySelectorAll(".cmp:checked")].map((c) => c.value);
    if (!ids.length) { ev.preventDefault(); showNotice("Select runs to compare"); return; }
    document.getElementById("compare-runs").value = ids.join(",");
  });
});
