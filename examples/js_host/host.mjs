// A small npc-sdk host in JavaScript (Node 18+, no packages), written from spec/ and the model's
// X.npc.json alone: the observation a host builds (the linear sensor L_t from the sidecar's layout,
// the visual frame, the oldest-first frame stack padded with the first frame), the command sampler
// (SplitMix64), and the axis map of a y-up engine (Godot). It runs the model elsewhere (e.g.
// onnxruntime-web); here it replays spec/vectors to prove its numbers equal the reference runtime's.
//
//   node examples/js_host/host.mjs spec/vectors

import { readFileSync } from "node:fs";
import { join } from "node:path";

// ---- The linear sensor L_t (spec/observation.md), laid out by the sidecar's observation.linear_fields.
export function linearFrame(sidecar, s, animationStatus = sidecar.animation_status) {
  const o = sidecar.observation;
  const fields = animationStatus
    ? o.linear_fields
    : o.linear_fields.filter((f) => f.name !== "grounded" && f.name !== "height");
  const paper = fields.filter((f) => !ROUTE_FIELDS.has(f.name));
  const out = new Float32Array(paper.reduce((n, f) => n + f.size, 0));
  let at = 0;
  const put = (name, values) => {
    const f = paper.find((x) => x.name === name);
    if (!f) return; // VAR1 has no grounded, height
    values.forEach((v, k) => (out[at + k] = v));
    at += f.size;
  };
  const [px, py, pz] = s.position;
  const [gx, gy, gz] = s.goal;
  const dx = gx - px, dy = gy - py, dz = gz - pz;
  const dist = Math.hypot(dx, dy, dz);
  const d = dist > 0 ? [dx / dist, dy / dist, dz / dist] : [0, 0, 0];
  const f = [Math.cos(s.yaw), Math.sin(s.yaw), 0];
  const clip = (x, lo, hi) => Math.min(Math.max(x, lo), hi);
  const onehot = new Array(6).fill(0);
  if (s.previous_command >= 0) onehot[s.previous_command] = 1;
  put("goal_direction", d);
  put("goal_distance", [Math.min(dist / o.distance_scale, 1)]);
  put("forward", f);
  put("goal_alignment", [f[0] * d[0] + f[1] * d[1] + f[2] * d[2]]);
  if (animationStatus) {
    put("grounded", [s.grounded ? 1 : 0]);
    put("height", [clip(pz / o.height_scale, 0, 1)]);
  }
  put("touch_wall", [s.touch_wall ? 1 : 0]);
  put("touch_goal", [s.touch_goal ? 1 : 0]);
  put("previous_command", onehot);
  put("reward", [clip(s.reward, -o.reward_clip, o.reward_clip)]);
  return out;
}
const ROUTE_FIELDS = new Set([
  "route_direction", "route_distance", "route_height", "next_link", "next_link_distance",
  "next_link_bearing", "next_link_reach", "route_remaining", "off_route",
]);

// ---- The visual frame: integer object codes (row 0 at the top, col 0 at the left) to code / 8.
export function visualFrame(codes) {
  const out = new Float32Array(900);
  for (let k = 0; k < 900; k++) {
    const c = codes[k];
    if (!Number.isInteger(c) || c < 0 || c > 8) throw new RangeError(`pixel ${k} holds code ${c}, expected 0..8`);
    out[k] = c / 8;
  }
  return out;
}

// ---- The frame stack: T slots, oldest first; a reset fills every slot with the first frame.
export class FrameStack {
  constructor(frames, size) {
    this.frames = frames;
    this.size = size;
    this.linear = new Float32Array(frames * size);
    this.visual = new Float32Array(frames * 900);
  }
  reset(visual, linear) {
    for (let t = 0; t < this.frames; t++) {
      this.visual.set(visual, t * 900);
      this.linear.set(linear, t * this.size);
    }
  }
  push(visual, linear) {
    this.visual.copyWithin(0, 900);
    this.linear.copyWithin(0, this.size);
    this.visual.set(visual, (this.frames - 1) * 900);
    this.linear.set(linear, (this.frames - 1) * this.size);
  }
}

// ---- Sampling (spec/c_abi.md, "Sampling"): SplitMix64, u = (word >> 11) * 2^-53.
const MASK = (1n << 64n) - 1n;
export class Sampler {
  constructor(seed) { this.state = BigInt(seed) & MASK; }
  next() {
    this.state = (this.state + 0x9e3779b97f4a7c15n) & MASK;
    let z = this.state;
    z = ((z ^ (z >> 30n)) * 0xbf58476d1ce4e5b9n) & MASK;
    z = ((z ^ (z >> 27n)) * 0x94d049bb133111ebn) & MASK;
    return z ^ (z >> 31n);
  }
  sample(probs) {
    let total = 0;
    for (const p of probs) total += p;
    const u = Number(this.next() >> 11n) * 2 ** -53 * total;
    let acc = 0, last = 0;
    for (let k = 0; k < probs.length; k++) {
      if (probs[k] > 0) last = k;
      acc += probs[k];
      if (u < acc) return k;
    }
    return last;
  }
}

// ---- Axes (spec/hosting.md): Godot is right-handed and y up; the SDK right-handed and z up.
export const godot = {
  toSdk: ([x, y, z]) => [x, -z, y],
  fromSdk: ([x, y, z]) => [x, z, -y],
  yawToSdk: (rotationY) => rotationY, // a body modelled facing +x
};

// ---- Replay spec/vectors.
function main(dir) {
  const read = (name) => JSON.parse(readFileSync(join(dir, name), "utf8"));
  const group = read("group.json");
  const sidecar = JSON.parse(group.contract);
  const tol = group.tolerance.float32;
  let passed = 0, failed = 0;
  const check = (ok, what) => {
    if (ok) passed++;
    else { failed++; console.log(`mismatch: ${what}`); }
  };
  const close = (a, b) => a.length === b.length && a.every((v, k) => Math.abs(v - b[k]) <= tol);
  const obs = read("observation.json");
  obs.linear_frames.forEach((c, i) => {
    check(close(Array.from(linearFrame(sidecar, c, c.animation_status)), c.linear), `linear_frames[${i}]`);
  });
  const digits = (text) => Array.from(text, (ch) => ch.charCodeAt(0) - 48);
  obs.visual_frames.forEach((c, i) => check(close(Array.from(visualFrame(digits(c.image))), c.visual), `visual_frames[${i}]`));
  const stack = new FrameStack(obs.stack.frames, obs.stack.pushed[0].linear_frame.length);
  obs.stack.pushed.forEach((f, i) => {
    const v = visualFrame(digits(f.image));
    if (i === 0) stack.reset(v, f.linear_frame);
    else stack.push(v, f.linear_frame);
    const firsts = [];
    for (let t = 0; t < stack.frames; t++) firsts.push(...stack.visual.slice(t * 900, t * 900 + 4));
    const want = obs.stack.after_each[i];
    check(close(Array.from(stack.linear), want.linear) && close(firsts, want.visual_first_values), `stack frame ${i}`);
  });
  const sampling = read("sampling.json");
  for (const [seed, words] of Object.entries(sampling.words)) {
    const s = new Sampler(BigInt(seed));
    const got = words.map(() => "0x" + s.next().toString(16).toUpperCase().padStart(16, "0"));
    check(JSON.stringify(got) === JSON.stringify(words), `sampling seed ${seed}`);
  }
  const s = new Sampler(sampling.seed);
  sampling.draws.forEach((d, i) => check(s.sample(d.probs) === d.command, `sampling draw ${i}`));
  // The group's recorded decisions: the paper part of each decider's newest linear frame, rebuilt
  // from that frame's sensors and the outputs before it (the controller's pose is the feet).
  const size = sidecar.observation.linear_size;
  const last = (row) => row.slice((sidecar.frame_stack - 1) * size, (sidecar.frame_stack - 1) * size + 12);
  let call = 0;
  group.frames.forEach((frame, f) => {
    const deciding = Object.entries(frame.outputs).filter(([, o]) => o.decided).map(([k]) => Number(k));
    if (!deciding.length) return;
    const rows = group.decisions[call++].linear;
    deciding.forEach((k, r) => {
      const pos = frame.sensors[k].position;
      const npc = group.npcs[k];
      // The goal fields look at the goal here (these routes are shorter than the 40 m goal horizon);
      // the feet's z is the controller's, from the previous frame's output (0 at the first).
      const prev = f > 0 ? group.frames[f - 1].outputs[k] : { z: npc.position[2], yaw: npc.yaw, grounded: true };
      const want = last(rows[r]);
      const got = linearFrame(sidecar, {
        position: [pos[0], pos[1], prev.z], goal: npc.goal, yaw: prev.yaw, grounded: prev.grounded,
        touch_wall: false, touch_goal: false, previous_command: -1, reward: 0,
      }).slice(0, 10); // d_t, D_t, f_t, δ_t, g_t, h_t: what the sensors and the pose give
      check(close(Array.from(got), want.slice(0, 10)), `group frame ${f} NPC ${k}: goal, forward and status fields`);
    });
  });
  // A worked axis example of spec/hosting.md: Godot (3, 0.5, -4) is SDK (3, 4, 0.5) and back.
  const p = godot.toSdk([3, 0.5, -4]);
  check(p[0] === 3 && p[1] === 4 && p[2] === 0.5 && godot.fromSdk(p).every((v, k) => v === [3, 0.5, -4][k]), "godot axes");
  console.log(`${passed} passed, ${failed} failed`);
  return failed ? 1 : 0;
}

if (import.meta.url === `file://${process.argv[1]}`) process.exit(main(process.argv[2] ?? "spec/vectors"));
