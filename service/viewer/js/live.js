// The live page: every stream sent to /viewer/live/bridge, drawn raw and corrected side by side,
// its gestures and captures listed, and a capture's results shown as search results.
import { apiKey, askKey, el } from "./api.js";
import { SkeletonView } from "./skeleton.js";
import { showResults } from "./results.js";
import { queryByClip } from "./search.js";

let raw = null;
let corrected = null;
let socket = null;
let bones = [];
let frames = [];

function line(text) {
  const log = document.getElementById("live-gestures");
  log.append(el("li", {}, text));
  while (log.children.length > 50) log.firstChild.remove();
  log.scrollTop = log.scrollHeight;
}

function state(text) {
  document.getElementById("live-state").textContent = text;
}

async function onResults(body) {
  // The capture itself, as the query: the frames between the two claps.
  const records = frames.slice();
  const motion = { fps: 30, bones, frames: records.map((f) => f.map(([x, y, z]) => [-x * 100, y * 100, -z * 100])) };
  await showResults(document.getElementById("live-results"), {
    title: `capture (${body.query?.reason ?? "stream"})`, meta: [`${records.length} frames`], motion,
  }, body, queryByClip);
}

function onMessage({ direction, message }) {
  const type = message.type;
  if (direction === "in" && type === "frame") {
    const joints = message.joints.slice(0, 20);
    raw.setPose(joints, bones);
    if (capturing) frames.push(joints);
    counts.frames++;
    if (counts.frames % 15 === 0) state(`receiving: ${counts.frames} frames${capturing ? " (capturing)" : ""}`);
  } else if (type === "corrected") {
    corrected.setPose(message.joints, bones, 0x16a34a);
  } else if (type === "gesture") {
    line(`${message.timestamp.toFixed(2)} s  ${message.name}${message.value != null ? ` ${message.value}` : ""}`);
  } else if (type === "capture") {
    capturing = message.state === "started";
    if (capturing) frames = [];
    line(`capture ${message.state} (${message.reason}, ${message.frames} frames)`);
  } else if (type === "results") {
    line(`results: ${message.results.length} clips`);
    onResults(message).catch(() => {});
  } else if (type === "ready" && direction === "out") {
    line(`stream opened (correction: ${message.correction ? "on" : "off"})`);
    if (!message.correction && !noted) {
      corrected.note("no correction model on the server (MOCAP_CORRECTION_MODEL): nothing to draw");
      noted = true;
    }
  } else if (type === "warning" || type === "error") {
    line(`${type}: ${message.code || message.error} ${message.detail || ""}`);
  }
}

let capturing = false;
let noted = false;
const counts = { frames: 0 };

export async function startLive() {
  if (socket && socket.readyState <= 1) return;
  if (!raw) {
    raw = new SkeletonView(document.getElementById("live-raw"));
    corrected = new SkeletonView(document.getElementById("live-corrected"));
    bones = (await (await fetch("/viewer/skeleton.json")).json()).bones;
  }
  const key = apiKey() || (await askKey());
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  socket = new WebSocket(`${scheme}://${location.host}/viewer/live/watch?api_key=${encodeURIComponent(key)}`);
  socket.addEventListener("message", (event) => onMessage(JSON.parse(event.data)));
  socket.addEventListener("open", () => state("waiting for a stream on /viewer/live/bridge"));
  socket.addEventListener("close", (event) => state(`not connected (${event.code} ${event.reason})`));
}
