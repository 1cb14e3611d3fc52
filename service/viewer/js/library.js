// The library page: pages of clips with their filmstrips, filtered by label, tag and source.
import { download, el, getBlob, getJSON } from "./api.js";
import { queryByClip } from "./search.js";

const PAGE = 12;
let offset = 0;
let total = 0;

// Filmstrips are rendered by the server (a second or so each the first time): two at a time.
const queue = [];
let running = 0;
function loadStrip(img, id) {
  queue.push([img, id]);
  pump();
}
function pump() {
  while (running < 2 && queue.length) {
    const [img, id] = queue.shift();
    running++;
    getBlob(`/v1/clips/${id}/filmstrip.png?panels=6`)
      .then((blob) => { img.src = URL.createObjectURL(blob); })
      .catch(() => { img.alt = "no filmstrip"; })
      .finally(() => { running--; pump(); });
  }
}

function filters() {
  const form = new FormData(document.getElementById("library-filters"));
  const params = new URLSearchParams();
  for (const [name, value] of form) if (String(value).trim()) params.set(name, String(value).trim());
  return params;
}

function clipCard(clip) {
  const img = el("img", { class: "filmstrip", alt: `filmstrip of clip ${clip.id}` });
  loadStrip(img, clip.id);
  return el("div", { class: "card clip", "data-id": clip.id },
    el("h3", {}, `${clip.label ?? "(no label)"} — clip ${clip.id}`),
    img,
    el("div", { class: "meta" }, `${clip.duration_s.toFixed(1)} s · ${clip.source_path}`,
      clip.tags && clip.tags.length ? ` · tags: ${clip.tags.join(", ")}` : ""),
    el("div", {},
      el("button", { type: "button", class: "query", onclick: () => queryByClip(clip.id) }, "Find similar"),
      el("button", { type: "button", onclick: () => download(`/v1/clips/${clip.id}/bvh`, `clip_${clip.id}.bvh`) }, "BVH")),
  );
}

export async function loadLibrary() {
  const params = filters();
  params.set("offset", String(offset));
  params.set("limit", String(PAGE));
  const page = await getJSON(`/v1/clips?${params}`);
  total = page.total;
  queue.length = 0;
  document.getElementById("library-clips").replaceChildren(...page.items.map(clipCard));
  const last = Math.min(offset + page.items.length, total);
  document.getElementById("library-range").textContent = `${total ? offset + 1 : 0}–${last} of ${total}`;
}

export async function loadLabels() {
  // Every label of the library, for the filters' suggestions.
  const labels = new Set();
  for (let start = 0; ; start += 1000) {
    const page = await getJSON(`/v1/clips?offset=${start}&limit=1000`);
    for (const clip of page.items) if (clip.label) labels.add(clip.label);
    if (start + page.items.length >= page.total || !page.items.length) break;
  }
  document.getElementById("labels").replaceChildren(...[...labels].sort().map((l) => el("option", { value: l })));
}

export function initLibrary() {
  document.getElementById("library-filters").addEventListener("submit", (e) => {
    e.preventDefault();
    offset = 0;
    loadLibrary().catch(() => {});
  });
  document.getElementById("library-prev").addEventListener("click", () => {
    offset = Math.max(0, offset - PAGE);
    loadLibrary().catch(() => {});
  });
  document.getElementById("library-next").addEventListener("click", () => {
    if (offset + PAGE < total) offset += PAGE;
    loadLibrary().catch(() => {});
  });
}
