// The synthesis page: pick clips (and/or BVH files), submit a synthesis job, watch its progress,
// play the variants overlaid on one another, download them.
import { download, el, getBlob, getJSON, postFile, postFiles, postJSON, status } from "./api.js";
import { SkeletonView, seek } from "./skeleton.js";

let view = null;
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

async function listClips() {
  const form = new FormData(document.getElementById("synthesis-form"));
  const params = new URLSearchParams({ limit: "200" });
  for (const name of ["label", "tag"]) {
    const value = String(form.get(name) || "").trim();
    if (value) params.set(name, value);
  }
  const page = await getJSON(`/v1/clips?${params}`);
  const tags = (clip) => (clip.tags && clip.tags.length ? ` [${clip.tags.join(", ")}]` : "");
  document.getElementById("synthesis-clips").replaceChildren(...page.items.map((clip) =>
    el("label", { class: "pick" }, el("input", { type: "checkbox", value: clip.id }),
      ` ${clip.label ?? ""} #${clip.id}${tags(clip)}`, el("br"))));
}

async function waitFor(jobId) {
  const progress = document.getElementById("synthesis-progress");
  const state = document.getElementById("synthesis-state");
  progress.hidden = false;
  for (;;) {
    const job = await getJSON(`/v1/jobs/${jobId}`);
    progress.value = job.progress ?? 0;
    state.textContent = `job ${jobId.slice(0, 8)}: ${job.status}` +
      (job.progress_message ? ` — ${job.progress_message}` : "") + (job.error ? ` — ${job.error}` : "");
    if (["succeeded", "failed", "dead", "cancelled"].includes(job.status)) return job;
    await sleep(500);
  }
}

async function showVariants(job) {
  const names = (job.result_files || []).filter((n) => n.endsWith(".bvh")).sort();
  const base = `/v1/jobs/${job.id}/result`;
  const blobs = await Promise.all(names.map((n) => getBlob(`${base}?file=${encodeURIComponent(n)}`)));
  const motions = await Promise.all(blobs.map((b, i) => postFile("/viewer/motion", new File([b], names[i]))));
  if (view) view.dispose();
  view = new SkeletonView(document.getElementById("synthesis-variants"));
  view.setMotions(motions, { opacity: 0.8 });
  seek(0);
  const links = names.map((n) => el("li", {}, el("button", { type: "button", class: "variant",
    onclick: () => download(`${base}?file=${encodeURIComponent(n)}`, n) }, n)));
  links.push(el("li", {}, el("button", { type: "button",
    onclick: () => download(base, `variants_${job.id.slice(0, 8)}.zip`) }, "all (zip)")));
  document.getElementById("synthesis-downloads").replaceChildren(...links);
}

async function submit() {
  const form = new FormData(document.getElementById("synthesis-form"));
  const clipIds = [...document.querySelectorAll("#synthesis-clips input:checked")].map((i) => Number(i.value));
  const files = [...document.getElementById("synthesis-files").files];
  const uploads = files.length ? (await postFiles("/v1/uploads", files)).files : [];
  const body = {
    clip_ids: clipIds, uploads,
    variants: Number(form.get("variants")), seconds: Number(form.get("seconds")), seed: Number(form.get("seed")),
  };
  status("submitting the synthesis job…");
  const { job } = await postJSON("/v1/jobs/synthesis", body);
  status("");
  const done = await waitFor(job.id);
  if (done.status === "succeeded") await showVariants(done);
}

export function initSynthesis() {
  document.getElementById("synthesis-list").addEventListener("click", () => listClips().catch(() => {}));
  document.getElementById("synthesis-form").addEventListener("submit", (e) => {
    e.preventDefault();
    submit().catch(() => {});
  });
}

export { listClips };
