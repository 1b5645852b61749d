// Rating study page: ask for a participant ID, then show one image at a time until done.
"use strict";

const state = { subject: null, item: null, busy: false, shownAt: 0 };
const $ = (id) => document.getElementById(id);

function show(section) {
  for (const id of ["start", "rate", "done"]) $(id).hidden = id !== section;
}

function showError(message) {
  $("error").textContent = message;
  $("error").hidden = !message;
}

async function api(path, options) {
  const response = await fetch(path, { cache: "no-store", ...options });
  const body = await response.json().catch(() => ({}));
  return { status: response.status, ok: response.ok, body };
}

function setBusy(busy) {
  state.busy = busy;
  document.body.classList.toggle("busy", busy);
}

function showProgress(item) {
  $("progress-text").textContent = `${Math.min(item.rated + 1, item.total)} / ${item.total}`;
  $("progress-bar").max = item.total;
  $("progress-bar").value = item.rated;
}

// The progress moves on, and keys and clicks count again, once the next image is on screen.
function render(item) {
  state.item = item;
  if (item.done) {
    showProgress(item);
    $("done-count").textContent = String(item.total);
    show("done");
    setBusy(false);
    return;
  }
  show("rate");
  const img = $("tower");
  img.onload = () => { showProgress(item); state.shownAt = performance.now(); setBusy(false); };
  img.onerror = () => showError("Could not load the image; reload the page to try again.");
  img.dataset.imageId = item.image_id;
  img.src = item.image_url;
}

async function start(subject) {
  setBusy(true);
  const { ok, body } = await api(`/api/next?subject=${encodeURIComponent(subject)}`);
  if (!ok) { setBusy(false); showError(body.detail || "Could not start."); return; }
  state.subject = subject;
  localStorage.setItem("goalrl-study-subject", subject);
  history.replaceState(null, "", `/?subject=${encodeURIComponent(subject)}`);
  showError("");
  render(body);
}

async function rate(rating) {
  if (state.busy || !state.item || state.item.done) return;
  setBusy(true);
  const payload = { subject: state.subject, image_id: state.item.image_id, rating,
                    response_ms: Math.round(performance.now() - state.shownAt) };
  const { status, ok, body } = await api("/api/rate", {
    method: "POST", headers: { "Content-Type": "application/json" },
    body: JSON.stringify(payload),
  });
  if (ok) { showError(""); render(body.next); return; }
  if (status === 409) { await start(state.subject); return; }  // already saved: move on
  setBusy(false);
  showError(body.detail || `The rating was not saved (HTTP ${status}); please try again.`);
}

document.addEventListener("keydown", (event) => {
  if ($("rate").hidden || event.altKey || event.ctrlKey || event.metaKey) return;
  if (event.key >= "1" && event.key <= "5") { event.preventDefault(); rate(Number(event.key)); }
});

for (const button of document.querySelectorAll("#choices button")) {
  button.addEventListener("click", () => rate(Number(button.dataset.rating)));
}

$("start-form").addEventListener("submit", (event) => {
  event.preventDefault();
  start($("subject").value.trim());
});

const fromUrl = new URLSearchParams(location.search).get("subject");
$("subject").value = fromUrl || localStorage.getItem("goalrl-study-subject") || "";
if (fromUrl) start(fromUrl);
