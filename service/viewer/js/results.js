// A query and its ranked results, each animated in its own card, in step on the shared clock.
import { SkeletonView, COLOURS } from "./skeleton.js";
import { download, el, getJSON } from "./api.js";

let shown = [];

export function clearCards() {
  for (const view of shown) view.dispose();
  shown = [];
}

export function clipMotion(id) {
  return getJSON(`/v1/clips/${id}/motion?stride=2`);
}

function card({ title, meta, motion, colour, actions, query }) {
  const box = el("div", { class: "view" });
  const node = el("div", { class: query ? "card query" : "card result" },
    el("h3", {}, title), el("div", { class: "meta" }, ...meta), box, el("div", {}, ...actions));
  return { node, box, motion, colour };
}

// A subsequence hit's stretch of its clip ([start_s, end_s]), or null for a whole-clip result.
function stretch(result) {
  return result.start_s != null && result.end_s != null ? [result.start_s, result.end_s] : null;
}

function duration(result) {
  const range = stretch(result);
  if (!range) return ` · ${result.duration_s.toFixed(1)} s`;
  return [" · ", el("span", { class: "interval" }, `${range[0].toFixed(1)}–${range[1].toFixed(1)} s`),
    ` of ${result.duration_s.toFixed(1)} s`];
}

// query: {title, motion, meta}; body: a search response; onQuery(id) makes a result the query;
// current() is false when a newer search has started (then nothing is drawn).
export async function showResults(container, query, body, onQuery, current = () => true) {
  const motions = await Promise.all(body.results.map((r) => clipMotion(r.id)));
  if (!current()) return;
  clearCards();
  const cards = [card({
    title: `query: ${query.title}`, meta: query.meta || [], motion: query.motion,
    colour: COLOURS[0], actions: query.actions || [], query: true,
  })];
  body.results.forEach((result, i) => {
    // A stretch plays from its start to its end, and again: the rest of the clip is not drawn.
    const range = stretch(result);
    cards.push(card({
      title: `#${i + 1} ${result.label ?? "(no label)"} — clip ${result.id}`,
      meta: [el("span", { class: "score" }, `score ${result.score.toFixed(3)}`), duration(result), ` · ${result.source_path}`].flat(),
      motion: range ? { ...motions[i], range } : motions[i],
      colour: COLOURS[(i + 1) % COLOURS.length],
      actions: [
        el("button", { type: "button", class: "as-query", onclick: () => onQuery(result.id) }, "Use as query"),
        el("button", { type: "button", onclick: () => download(`/v1/clips/${result.id}/bvh`, `clip_${result.id}.bvh`) }, "BVH"),
      ],
    }));
  });
  container.replaceChildren(...cards.map((c) => c.node));
  for (const c of cards) {
    const view = new SkeletonView(c.box);
    view.setMotions([{ ...c.motion, colour: c.colour }]);
    shown.push(view);
  }
}
