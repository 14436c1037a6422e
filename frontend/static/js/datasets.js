// Datasets page: launch generate/perturb/import jobs, show their progress, reload when one
// succeeds (a warning in its result survives the reload as the page notice); delete a dataset
// (asked in the page, as on its detail page); say so when every dataset is archived.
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
        smoothing_s: numberField("pert-smoothing"),
      });
    });
  }

  document.getElementById("import-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    launch("import_lerobot", {
      source: field("imp-source").trim(), name: field("imp-name"), world: field("imp-world"),
    });
  });

  // Each row's delete is the detail page's lifecycle box (lifecycle.js), archive buttons left
  // out: the same in-page confirmation, refusal notice and "deleted" notice back on this list.
  for (const tpl of document.querySelectorAll("#datasets-table template.ds-lifecycle")) {
    const content = tpl.content.cloneNode(true);
    for (const s of content.querySelectorAll("script")) s.remove();  // lifecycle.js is loaded
    const box = content.querySelector(".lifecycle");
    box.removeAttribute("id");
    box.dataset.lifecycleList = window.location.pathname + window.location.search;
    for (const el of box.querySelectorAll(".lc-archive, .lc-unarchive")) el.hidden = true;
    for (const el of box.querySelectorAll(".archived-badge")) el.remove();  // the name cell has one
    const del = box.querySelector(".lc-delete");
    del.classList.add("ds-delete");
    del.textContent = "delete";
    tpl.replaceWith(box);
    initLifecycle(box);
  }

  // Nothing listed because everything is archived: say so, with the way to see them.
  const empty = document.getElementById("datasets-empty");
  if (empty && document.getElementById("archived-toggle").dataset.shown !== "true") {
    api("GET", "/api/datasets?archived=true").then((all) => {
      const n = all.filter((d) => d.archived).length;
      if (!n) return;
      const cell = empty.cells[0];
      cell.textContent = `${n === 1 ? "The only dataset is" : `All ${n} datasets are`} archived — `;
      const link = document.createElement("a");
      link.id = "empty-show-archived";
      link.href = "?archived=true";
      link.textContent = "show archived";
      cell.append(link);
    }).catch(() => {});
  }
});
