// Stick figures drawn with three.js, and one clock that keeps every view in step.
import * as THREE from "three";

export const COLOURS = [0x2563eb, 0xdc2626, 0x16a34a, 0x9333ea, 0xea580c, 0x0891b2, 0xdb2777, 0x65a30d];

// Every view on the page, redrawn on each animation frame at the shared time.
const views = new Set();
export const clock = { playing: true, time: 0, last: performance.now(), listeners: new Set() };

function tick(now) {
  if (clock.playing) clock.time += (now - clock.last) / 1000;
  clock.last = now;
  for (const view of views) view.draw(clock.time);
  for (const listener of clock.listeners) listener(clock.time);
  requestAnimationFrame(tick);
}
requestAnimationFrame(tick);

export function setPlaying(playing) {
  clock.playing = playing;
}

export function seek(time) {
  clock.time = time;
}

function figure(bones, colour, opacity) {
  const positions = new Float32Array(bones.length * 2 * 3);
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute("position", new THREE.BufferAttribute(positions, 3));
  const material = new THREE.LineBasicMaterial({ color: colour, transparent: opacity < 1, opacity });
  const lines = new THREE.LineSegments(geometry, material);
  const jointGeometry = new THREE.BufferGeometry();
  jointGeometry.setAttribute("position", new THREE.BufferAttribute(new Float32Array(20 * 3), 3));
  const points = new THREE.Points(
    jointGeometry,
    new THREE.PointsMaterial({ color: colour, size: 6, sizeAttenuation: false }),
  );
  return { lines, points, bones };
}

function pose(fig, joints, scale, offset) {
  const line = fig.lines.geometry.attributes.position;
  fig.bones.forEach(([a, b], i) => {
    const pa = joints[a], pb = joints[b];
    if (!pa || !pb) return;
    line.setXYZ(2 * i, pa[0] * scale + offset[0], pa[1] * scale + offset[1], pa[2] * scale + offset[2]);
    line.setXYZ(2 * i + 1, pb[0] * scale + offset[0], pb[1] * scale + offset[1], pb[2] * scale + offset[2]);
  });
  line.needsUpdate = true;
  const points = fig.points.geometry.attributes.position;
  for (let j = 0; j < Math.min(joints.length, points.count); j++) {
    const p = joints[j];
    points.setXYZ(j, p[0] * scale + offset[0], p[1] * scale + offset[1], p[2] * scale + offset[2]);
  }
  points.needsUpdate = true;
  fig.lines.geometry.computeBoundingSphere();
  fig.points.geometry.computeBoundingSphere();
}

// The frames [first, end) a motion plays: all of them, or those of its range [start_s, end_s]
// (a subsequence hit's stretch: frame i is at i / fps from the clip's first frame).
export function playedFrames(motion) {
  const n = motion.frames.length;
  if (!motion.range) return [0, n];
  const first = Math.max(0, Math.min(n - 1, Math.round(motion.range[0] * motion.fps)));
  const end = Math.max(first + 1, Math.min(n, Math.round(motion.range[1] * motion.fps) + 1));
  return [first, end];
}

// A canvas showing one or more motions overlaid at the clock's time.
// motion: {frames: [[[x,y,z]×20]…], fps, bones, range?: [start_s, end_s]}; positions in
// centimetres, Y up. A motion with a range plays that stretch only, from its start at time 0,
// and loops at its end. The canvas's data-frame is the frame its first motion shows (for tests).
export class SkeletonView {
  constructor(container) {
    this.container = container;
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(1);
    this.renderer.setClearColor(0xffffff);
    this.canvas = this.renderer.domElement;
    this.canvas.classList.add("skeleton");
    container.replaceChildren(this.canvas);
    this.scene = new THREE.Scene();
    this.grid = new THREE.GridHelper(400, 16, 0xcccccc, 0xe5e5e5);
    this.scene.add(this.grid);
    this.camera = new THREE.PerspectiveCamera(40, 1, 1, 5000);
    this.motions = [];
    this.figures = [];
    this.resize();
    this.frame(0, 100, 0, 250);
    views.add(this);
  }

  resize() {
    const width = this.container.clientWidth || 300;
    const height = this.container.clientHeight || 240;
    this.renderer.setSize(width, height, true);
    this.camera.aspect = width / height;
    this.camera.updateProjectionMatrix();
  }

  frame(cx, cy, cz, size) {
    this.camera.position.set(cx + size * 0.9, cy + size * 0.35, cz + size * 1.6);
    this.camera.lookAt(cx, cy, cz);
  }

  clear() {
    for (const fig of this.figures) this.scene.remove(fig.lines, fig.points);
    this.figures = [];
    this.motions = [];
  }

  // Motions overlaid on one another (as the thesis's variation figures draw them).
  setMotions(motions, { opacity = 1 } = {}) {
    this.clear();
    const box = new THREE.Box3();
    motions.forEach((motion, i) => {
      const fig = figure(motion.bones, motion.colour ?? COLOURS[i % COLOURS.length], opacity);
      this.scene.add(fig.lines, fig.points);
      this.figures.push(fig);
      this.motions.push(motion);
      const [first, end] = playedFrames(motion);
      for (const f of motion.frames.slice(first, end)) for (const p of f) box.expandByPoint(new THREE.Vector3(...p));
    });
    if (!box.isEmpty()) {
      const c = box.getCenter(new THREE.Vector3());
      const s = box.getSize(new THREE.Vector3());
      this.frame(c.x, c.y, c.z, Math.max(s.x, s.y, s.z, 150));
    }
    this.draw(clock.time);
  }

  // One live pose (metres, Kinect camera space: x right, y up, z away from the sensor).
  setPose(joints, bones, colour = COLOURS[0]) {
    if (!this.figures.length) {
      const fig = figure(bones, colour, 1);
      this.scene.add(fig.lines, fig.points);
      this.figures.push(fig);
      // The sensor's view, from in front of the first pose (the user faces the sensor, -z).
      const c = joints.reduce((a, p) => [a[0] + p[0], a[1] + p[1], a[2] + p[2]], [0, 0, 0])
        .map((v) => (v / joints.length) * 100);
      this.grid.position.set(c[0], Math.min(...joints.map((p) => p[1])) * 100, c[2]);
      this.camera.position.set(c[0], c[1] + 30, c[2] - 380);
      this.camera.lookAt(c[0], c[1], c[2]);
    }
    pose(this.figures[0], joints, 100, [0, 0, 0]);
    this.render();
  }

  note(text) {
    // A line of text over the view (e.g. why it stays empty).
    const label = document.createElement("div");
    label.className = "note";
    label.textContent = text;
    this.container.append(label);
  }

  draw(time) {
    this.motions.forEach((motion, i) => {
      if (!motion.frames.length) return;
      const [first, end] = playedFrames(motion);
      const index = first + (Math.floor(time * motion.fps) % (end - first));
      pose(this.figures[i], motion.frames[index], 1, [0, 0, 0]);
      if (i === 0) this.canvas.dataset.frame = String(index);
    });
    this.render();
  }

  render() {
    this.renderer.render(this.scene, this.camera);
  }

  dispose() {
    views.delete(this);
    this.renderer.dispose();
    this.renderer.forceContextLoss();
  }
}

// How many pixels of a canvas are not the white background (for tests and sanity).
export function inkPixels(canvas) {
  const copy = document.createElement("canvas");
  copy.width = canvas.width;
  copy.height = canvas.height;
  const ctx = copy.getContext("2d");
  ctx.drawImage(canvas, 0, 0);
  const data = ctx.getImageData(0, 0, copy.width, copy.height).data;
  let ink = 0;
  for (let i = 0; i < data.length; i += 4) {
    const [r, g, b] = [data[i], data[i + 1], data[i + 2]];
    // Skeleton colours are saturated; the grid is grey.
    if (Math.max(r, g, b) - Math.min(r, g, b) > 60) ink++;
  }
  return ink;
}
window.inkPixels = inkPixels;
