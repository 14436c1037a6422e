// Studies page: the study form (a definition as JSON) and the YAML upload, both to POST
// /api/studies; a refusal (422, 409) is shown next to the field it names and in the notice.
// The form only collects what was typed: every check is the server's.
"use strict";

// A typed token as a number when it reads as one, else as typed (the server names the field).
function numberOrText(text) {
  const t = String(text).trim();
  return t !== "" && Number.isFinite(Number(t)) ? Number(t) : t;
}

function listField(id) {
  return field(id).split(",").map((t) => t.trim()).filter(Boolean).map(numberOrText);
}

// "L0=0, L3=0.005" -> [{name: "L0", eta: 0}, {name: "L3", eta: 0.005}]
function levelsField(id) {
  return field(id).split(",").map((t) => t.trim()).filter(Boolean).map((t) => {
    const [name, eta] = t.split("=");
    return eta === undefined ? { name: name.trim() } : { name: name.trim(), eta: numberOrText(eta) };
  });
}

// The `execution` axis: one option per ticked row ({mode, its fields, name when typed}), or
// undefined when none is ticked, so the body has no `execution` key and plans as without the
// axis. Each ticked row's inputs get the loc the server names them by (`execution.2.name`).
function executionAxis() {
  const options = [];
  for (const row of document.querySelectorAll("#exec-axis .exec-option")) {
    row.removeAttribute("data-loc");
    row.querySelectorAll("[data-field]").forEach((el) => el.removeAttribute("data-loc"));
    if (!row.querySelector(".exec-on").checked) continue;
    const i = options.length;
    const opt = { mode: row.dataset.mode };
    if (row.dataset.interpolation !== undefined) opt.project_interpolation = row.dataset.interpolation === "true";
    row.dataset.loc = `execution.${i}`;
    for (const el of row.querySelectorAll("[data-field]")) {
      el.dataset.loc = `execution.${i}.${el.dataset.field}`;
      const value = el.value.trim();
      if (el.dataset.field === "name") { if (value) opt.name = value; } else {
        opt[el.dataset.field] = el.type === "number" ? numberOrText(value) : value;
      }
    }
    options.push(opt);
  }
  return options.length ? options : undefined;
}

// An unticked row's fields are disabled: they say what the option would take, not what is sent.
function showExecutionRows() {
  for (const row of document.querySelectorAll("#exec-axis .exec-option")) {
    const on = row.querySelector(".exec-on").checked;
    row.querySelectorAll("[data-field]").forEach((el) => { el.disabled = !on; });
  }
}

function studyDefinition() {
  const kind = field("src-kind");
  const source = kind === "generate"
    ? { kind, n_episodes: numberOrText(field("src-n")), seed: numberOrText(field("src-seed")),
        world: field("src-world"), processes: numberOrText(field("src-procs")),
        obs_mode: field("src-mode") }
    : { kind, dataset_id: numberOrText(field("src-dataset-id")) };
  return {
    name: field("study-name"), description: field("study-description"), source,
    sizes: listField("study-sizes"), levels: levelsField("study-levels"),
    alpha: numberOrText(field("study-alpha")), smoothing_s: numberOrText(field("study-smoothing")),
    seed: numberOrText(field("study-seed")),
    train: { preset: field("train-preset"), overrides: JSON.parse(field("train-overrides") || "{}"),
             seeds: listField("train-seeds") },
    evaluation: {
      n_trials: numberOrText(field("eval-trials")), seed: numberOrText(field("eval-seed")),
      num_inference_steps: optionalNumber("eval-steps"), world: field("eval-world") || undefined,
      processes: numberOrText(field("eval-procs")),
      max_duration_s: numberOrText(field("eval-duration")),
    },
    analysis: document.getElementById("study-analysis").checked,
    execution: executionAxis(),
  };
}

function clearFieldErrors() {
  document.querySelectorAll(".field-error").forEach((el) => el.remove());
  document.querySelectorAll("[aria-invalid]").forEach((el) => el.removeAttribute("aria-invalid"));
}

function showFieldError(el, text) {
  const msg = document.createElement("span");
  msg.className = "field-error";
  msg.textContent = text;
  el.setAttribute("aria-invalid", "true");
  el.insertAdjacentElement("afterend", msg);
}

// The form element an error item names: its loc without "body" and the source's kind tag,
// then ever shorter prefixes ("execution.1.name" -> "execution.1" -> "execution",
// "levels.0.eta" -> "levels"); `fallback` when none matches.
function elementFor(loc, fallback) {
  const path = loc.filter((p) => p !== "body").map(String);
  if (path[0] === "source" && ["generate", "dataset"].includes(path[1])) path.splice(1, 1);
  for (let k = path.length; k > 0; k -= 1) {
    const el = document.querySelector(`#study-form [data-loc~="${path.slice(0, k).join(".")}"]`);
    if (el) return el;
  }
  return fallback;
}

function showRefusal(err, fallback, { byField }) {
  showNotice(`Study refused: ${err.message}`);
  for (const d of err.detail || []) {
    const where = (d.loc || []).filter((p) => p !== "body").join(".");
    showFieldError(byField ? elementFor(d.loc || [], fallback) : fallback,
      byField ? d.msg : `${where ? where + ": " : ""}${d.msg}`);
  }
}

async function submitStudy(payload, contentType, fallback, byField) {
  clearFieldErrors();
  try {
    const sub = await api("POST", "/api/studies", payload, contentType);
    showNotice(`Study ${sub.id} submitted: ${sub.created_jobs} jobs queued, ${sub.reused_jobs} reused`, "info");
    window.location.href = `/studies/${sub.id}`;
  } catch (err) {
    showRefusal(err, fallback, { byField });
  }
}

document.addEventListener("DOMContentLoaded", () => {
  const kind = document.getElementById("src-kind");
  const showSource = () => {
    document.getElementById("src-generate").hidden = kind.value !== "generate";
    document.getElementById("src-dataset").hidden = kind.value !== "dataset";
  };
  kind.addEventListener("change", showSource);
  showSource();
  document.querySelectorAll("#exec-axis .exec-on").forEach((box) => box.addEventListener("change", showExecutionRows));
  showExecutionRows();

  document.getElementById("study-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    let defn;
    try { defn = studyDefinition(); } catch (err) {  // the overrides' JSON
      clearFieldErrors();
      showFieldError(document.getElementById("train-overrides"), `not valid JSON: ${err.message}`);
      showNotice(`Overrides are not valid JSON: ${err.message}`);
      return;
    }
    submitStudy(defn, "application/json", document.getElementById("study-submit"), true);
  });

  document.getElementById("yaml-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const input = document.getElementById("yaml-file");
    clearFieldErrors();
    if (!input.files.length) { showFieldError(input, "choose a study file"); return; }
    submitStudy(await input.files[0].text(), "application/yaml", input, false);
  });
});
