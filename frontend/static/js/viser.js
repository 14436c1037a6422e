// Embedding a worker's viser view (teleop and replay pages).
"use strict";

function viserSrc(url) {
  // The worker reports http://127.0.0.1:PORT; the browser reaches it on the page's host.
  const u = new URL(url);
  u.hostname = window.location.hostname;
  return u.toString();
}

function embedViser(frame, url) {
  const src = viserSrc(url);
  if (frame.dataset.src !== src) {
    frame.dataset.src = src;
    frame.src = src;
  }
  frame.hidden = false;
}

function unembedViser(frame) {
  frame.hidden = true;
  frame.removeAttribute("src");
  frame.dataset.src = "";
}
