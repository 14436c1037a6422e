// Shared helpers: JSON requests with readable errors, the page notice, form fields, page data.
"use strict";

function showNotice(text, kind) {
  const el = document.getElementById("notice");
  if (!el) return;
  el.textContent = text;
  el.className = "notice" + (kind === "info" ? " info" : "");
  el.hidden = !text;
}

function describeError(body, status) {
  // FastAPI errors: {"detail": "text"} or {"detail": [{"loc": [...], "msg": "..."}]}
  if (body && Array.isArray(body.detail)) {
    return body.detail.map((d) => `${(d.loc || []).slice(1).join(".")}: ${d.msg}`).join("; ");
  }
  if (body && body.detail) return String(body.detail);
  return `HTTP ${status}`;
}

// A JSON request; `contentType` other than JSON sends `payload` as it is (a YAML file). A
// refusal throws an Error whose `status` and `detail` (the error items) a form can point at.
async function api(method, url, payload, contentType = "application/json") {
  const opts = { method, headers: { Accept: "application/json" }, credentials: "same-origin" };
  if (payload !== undefined) {
    opts.headers["Content-Type"] = contentType;
    opts.body = contentType === "application/json" ? JSON.stringify(payload) : payload;
  }
  const resp = await fetch(url, opts);
  let body = null;
  try { body = await resp.json(); } catch (e) { body = null; }
  if (!resp.ok) {
    const err = new Error(describeError(body, resp.status));
    err.status = resp.status;
    err.detail = body && Array.isArray(body.detail) ? body.detail : [];
    throw err;
  }
  return body;
}

function escapeHtml(s) {
  return String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
}

function field(id) { return document.getElementById(id).value; }
function numberField(id) { return Number(field(id)); }
// A number, or undefined (left out of the JSON body) when the field is empty.
function optionalNumber(id) { return field(id).trim() === "" ? undefined : numberField(id); }

// The page's data: the data attributes of <main> (data-run-id -> pageData().runId).
function pageData() { return document.querySelector("main").dataset; }
