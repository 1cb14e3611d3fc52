// The viewer's entry point: one page per hash (#library, #search, #synthesis, #live).
import { apiKey, askKey, forgetKey } from "./api.js";
import { initLibrary, loadLabels, loadLibrary } from "./library.js";
import { initSearch } from "./search.js";
import { initSynthesis, listClips } from "./synthesis.js";
import { startLive } from "./live.js";

const loaded = new Set();

function show() {
  const name = (location.hash || "#library").slice(1);
  for (const page of document.querySelectorAll(".page")) page.classList.toggle("active", page.id === `page-${name}`);
  for (const link of document.querySelectorAll("nav a")) link.classList.toggle("active", link.dataset.page === name);
  if (loaded.has(name)) return;
  loaded.add(name);
  if (name === "library") loadLibrary().then(loadLabels).catch(() => {});
  if (name === "synthesis") listClips().catch(() => {});
  if (name === "live") startLive().catch(() => {});
}

async function start() {
  initLibrary();
  initSearch();
  initSynthesis();
  document.getElementById("forget-key").addEventListener("click", () => { forgetKey(); askKey(); });
  if (!apiKey()) await askKey();
  window.addEventListener("hashchange", show);
  show();
  document.body.dataset.ready = "true";
}

start();
