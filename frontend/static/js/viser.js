// Embedding a worker's viser view (teleop, replay and hardware pages). A page may put a link
// <a id="FRAME-ID-link"> beside the iframe: it opens the same view in its own tab, and is shown
// exactly while the view is embedded.
"use strict";

function viserSrc(url) {
  // The worker reports http://127.0.0.1:PORT; the browser reaches it on the page's host.
  const u = new URL(url);
  u.hostname = window.location.hostname;
  return u.toString();
}

function viserLink(frame) {
  return document.getElementById(`${frame.id}-link`);
}

function embedViser(frame, url) {
  const src = viserSrc(url);
  if (frame.dataset.src !== src) {
    frame.dataset.src = src;
    frame.src = src;
  }
  frame.hidden = false;
  const link = viserLink(frame);
  if (link) {
    link.href = src;
    link.target = "_blank";
    link.rel = "noopener";
    link.hidden = false;
  }
}

function unembedViser(frame) {
  frame.hidden = true;
  frame.removeAttribute("src");
  frame.dataset.src = "";
  const link = viserLink(frame);
  if (link) {
    link.hidden = true;
    link.removeAttribute("href");
  }
}
