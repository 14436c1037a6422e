// Archive, unarchive and delete of a dataset, policy or evaluation run (the _lifecycle.html
// macro), and the "show archived" toggle of a list page. A refusal (409: something depends on
// it) shows the server's message in the page notice; a delete is confirmed in the page, then
// goes back to the list, which shows what happened (the notice is carried over the navigation).
"use strict";

const LIFECYCLE_NOTICE = "clab-lifecycle-notice";

function carryLifecycleNotice(text, kind) {
  sessionStorage.setItem(LIFECYCLE_NOTICE, JSON.stringify({ text, kind }));
}

function initLifecycle(box) {
  const { lifecycleCollection: collection, lifecycleId: id, lifecycleLabel: label } = box.dataset;
  const base = `/api/${collection}/${id}`;
  const confirmBar = box.querySelector(".lc-confirm");
  const capital = label.charAt(0).toUpperCase() + label.slice(1);

  async function act(method, url, done) {
    for (const b of box.querySelectorAll("button")) b.disabled = true;
    try {
      await api(method, url);
      done();
    } catch (err) {
      showNotice(`Could not ${method === "DELETE" ? "delete" : "change"} ${label}: ${err.message}`);
      confirmBar.hidden = true;
      for (const b of box.querySelectorAll("button")) b.disabled = false;
    }
  }

  box.querySelector(".lc-archive").addEventListener("click", () => act("POST", `${base}/archive`, () => {
    carryLifecycleNotice(`${capital} archived: kept, but left out of lists and forms`, "info");
    window.location.reload();
  }));
  box.querySelector(".lc-unarchive").addEventListener("click", () => act("POST", `${base}/unarchive`, () => {
    carryLifecycleNotice(`${capital} unarchived: listed again`, "info");
    window.location.reload();
  }));
  box.querySelector(".lc-delete").addEventListener("click", () => { confirmBar.hidden = false; });
  box.querySelector(".lc-confirm-no").addEventListener("click", () => { confirmBar.hidden = true; showNotice(""); });
  box.querySelector(".lc-confirm-yes").addEventListener("click", () => act("DELETE", `${base}?confirm=true`, () => {
    carryLifecycleNotice(`${capital} deleted`, "info");
    window.location.assign(box.dataset.lifecycleList);
  }));
}

// With archived items listed, mark their rows (the list pages render rows the same either way).
async function markArchivedRows(toggle) {
  if (toggle.dataset.shown !== "true") return;
  let items = [];
  try { items = await api("GET", `/api/${toggle.dataset.lifecycleCollection}?archived=true`); }
  catch (err) { showNotice(`Could not list archived items: ${err.message}`); return; }
  for (const item of items.filter((i) => i.archived)) {
    const row = document.querySelector(`tr[${toggle.dataset.rowAttr}='${item.id}']`);
    const cell = row && row.cells[1];
    if (!cell || cell.querySelector(".archived-badge")) continue;
    const badge = document.createElement("span");
    badge.className = "state archived-badge";
    badge.textContent = "archived";
    cell.append(" ", badge);
    row.classList.add("archived");
  }
}

document.addEventListener("DOMContentLoaded", () => {
  const carried = JSON.parse(sessionStorage.getItem(LIFECYCLE_NOTICE) || "null");
  if (carried) { sessionStorage.removeItem(LIFECYCLE_NOTICE); showNotice(carried.text, carried.kind); }
  const box = document.getElementById("lifecycle");
  if (box) initLifecycle(box);
  const toggle = document.getElementById("archived-toggle");
  if (toggle) markArchivedRows(toggle);
});
