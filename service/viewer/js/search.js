// The search page: query by upload or by a library clip; top-k side by side with scores.
import { download, el, getJSON, postFile, saveBlob, status } from "./api.js";
import { clock, seek, setPlaying } from "./skeleton.js";
import { clipMotion, showResults } from "./results.js";

const results = () => document.getElementById("search-results");
const k = () => Math.max(1, Math.min(20, Number(document.getElementById("search-k").value) || 5));
// The query string of a search: k, the part of the body unless it is the whole body, and
// subsequence=true when searching inside long takes.
const params = () => {
  const body = document.getElementById("search-body").value;
  const inside = document.getElementById("search-subsequence").checked;
  return `k=${k()}` + (body && body !== "whole" ? `&body=${encodeURIComponent(body)}` : "")
    + (inside ? "&subsequence=true" : "");
};

// The last query, run again when the settings change; a newer search supersedes an older one
// still in flight (its results are not drawn).
let rerun = null;
let generation = 0;

function summary(body, what) {
  const t = body.timings_ms ? ` in ${Math.round(body.timings_ms.total_ms ?? 0)} ms` : "";
  const part = body.query?.body ? `, ${body.query.body.name} only` : "";
  const hits = body.query?.subsequence ? "stretches of clips" : "clips";
  document.getElementById("search-summary").textContent =
    `${body.results.length} ${hits} most like ${what} (${body.method}${part}${t}); score is a distance, lower is closer`;
}

export async function queryByClip(id) {
  location.hash = "#search";
  rerun = () => queryByClip(id);
  const mine = ++generation;
  status(`searching like clip ${id}…`);
  const [body, motion, clip] = await Promise.all([
    getJSON(`/v1/clips/${id}/similar?${params()}`), clipMotion(id), getJSON(`/v1/clips/${id}`),
  ]);
  if (mine !== generation) return;
  await showResults(results(), {
    title: `${clip.label ?? ""} clip ${id}`,
    meta: [clip.source_path],
    motion,
    actions: [el("button", { type: "button", onclick: () => download(`/v1/clips/${id}/bvh`, `clip_${id}.bvh`) }, "BVH")],
  }, body, queryByClip, () => mine === generation);
  if (mine !== generation) return;
  summary(body, `clip ${id}`);
  seek(0);
  status("");
}

export async function queryByFile(file) {
  location.hash = "#search";
  rerun = () => queryByFile(file);
  const mine = ++generation;
  status(`searching like ${file.name}…`);
  const [body, motion] = await Promise.all([
    postFile(`/v1/search?${params()}`, file), postFile("/viewer/motion", file),
  ]);
  if (mine !== generation) return;
  const bvh = async () => {
    if (file.name.toLowerCase().endsWith(".bvh")) saveBlob(file, file.name);
    else status("the query is not a BVH file; download a library clip instead");
  };
  await showResults(results(), {
    title: file.name, meta: [`${motion.frames.length} frames at ${motion.fps.toFixed(0)} fps`], motion,
    actions: [el("button", { type: "button", onclick: bvh }, "BVH")],
  }, body, queryByClip, () => mine === generation);
  if (mine !== generation) return;
  summary(body, file.name);
  seek(0);
  status("");
}

export function initSearch() {
  for (const id of ["search-body", "search-subsequence"]) {
    document.getElementById(id).addEventListener("change", () => rerun && rerun().catch(() => {}));
  }
  const drop = document.getElementById("drop");
  const input = document.getElementById("query-file");
  input.addEventListener("change", () => input.files[0] && queryByFile(input.files[0]).catch(() => {}));
  drop.addEventListener("dragover", (e) => { e.preventDefault(); drop.classList.add("over"); });
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", (e) => {
    e.preventDefault();
    drop.classList.remove("over");
    const file = e.dataTransfer.files[0];
    if (file) queryByFile(file).catch(() => {});
  });
  const play = document.getElementById("search-play");
  play.addEventListener("click", () => {
    setPlaying(!clock.playing);
    play.textContent = clock.playing ? "Pause" : "Play";
  });
  const slider = document.getElementById("search-time");
  slider.addEventListener("input", () => { setPlaying(false); play.textContent = "Play"; seek(Number(slider.value) / 100); });
  clock.listeners.add((t) => { if (clock.playing) slider.value = String(Math.round((t * 100) % 1000)); });
}
