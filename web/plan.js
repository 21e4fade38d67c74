// The plan page: facts, live progress, downloads, Table I (plan against baseline), the
// side-view animation and the paper's figures.

import {
  getPlan, getTrajectory, getIterations, getRobot, cancelPlan, eventsUrl, trajectoryUrl, itemsOf, API, ApiError,
  getToken,
} from "./api.js";
import { el, clear, fmt, fmtTime } from "./dom.js";
import { createPlot } from "./plot.js";
import { createWalker, legLengthsKnown } from "./walker.js";
import { describeRobot, rotateRpy } from "./robot.js";

const TERMINAL = new Set(["succeeded", "failed", "cancelled"]);
const DEG = 180 / Math.PI;
export const COLORS = {
  plan: "#1b5fbf",
  baseline: "#d9730d",
  left: "#1b5fbf",
  right: "#c0392b",
  leftBase: "#7aa7e6",
  rightBase: "#e89a8f",
  ref: "#2b8a3e",
  cog: "#222222",
};

/** Energy saving of a plan against its baseline, as a fraction (0.36 = 36 % less). */
export function energySaving(metrics) {
  const e = metrics && metrics.energy_per_cycle_j;
  const b = metrics && metrics.baseline && metrics.baseline.energy_per_cycle_j;
  if (typeof e !== "number" || typeof b !== "number" || !(b > 0)) return null;
  return 1 - e / b;
}

export function statusBadge(status) {
  return el("span", { class: `badge status-${status}` }, status);
}

/** Renders the plan page; returns a cleanup function. */
export function renderPlan(root, id) {
  const state = { es: null, timers: [], plots: [], raf: null, destroyed: false, pollTimer: null };
  const cleanup = () => {
    state.destroyed = true;
    if (state.es) state.es.close();
    clearTimeout(state.pollTimer);
    if (state.raf) cancelAnimationFrame(state.raf);
    for (const p of state.plots) p.destroy();
  };
  load(root, id, state).catch((e) => {
    if (state.destroyed) return;
    clear(root);
    root.appendChild(el("h1", {}, "Plan"));
    root.appendChild(el("p", { class: "error", role: "alert" }, `Could not load plan ${id}: ${e.message}`));
  });
  return cleanup;
}

async function load(root, id, state) {
  clear(root);
  root.appendChild(el("p", { class: "loading" }, "Loading plan…"));
  const plan = await getPlan(id);
  if (state.destroyed) return;
  clear(root);
  renderHeader(root, plan, state);
  if (!TERMINAL.has(plan.status)) {
    watchProgress(root, plan, state);
    return;
  }
  if (plan.status !== "succeeded") return;
  const loading = el("p", { class: "loading", "aria-live": "polite" }, "Loading trajectory…");
  root.appendChild(loading);
  const robotName = (plan.request && plan.request.robot) || "hoap1";
  const hasBaseline = !!(plan.metrics && plan.metrics.baseline);
  let robot, traj, base, iters, baseIters;
  try {
    [robot, traj, base, iters, baseIters] = await Promise.all([
      getRobot(robotName),
      getTrajectory(id),
      hasBaseline ? getTrajectory(id, "baseline") : Promise.resolve(null),
      getIterations(id),
      hasBaseline ? getIterations(id, "baseline") : Promise.resolve(null),
    ]);
  } catch (e) {
    if (state.destroyed) return;
    loading.remove();
    renderMetrics(root, plan);
    root.appendChild(el("p", { class: "error", role: "alert" }, `Could not load the plan's results: ${e.message}`));
    return;
  }
  if (state.destroyed) return;
  loading.remove();
  const desc = describeRobot(robot, traj.joints || []);
  renderMetrics(root, plan);
  renderDrives(root, plan);
  renderAnimation(root, plan, traj, base, desc, state);
  renderPlots(root, plan, traj, base, { plan: itemsOf(iters), baseline: itemsOf(baseIters) }, desc, state);
}

function planSummary(plan) {
  const r = plan.request || {};
  const g = r.gait;
  if (g) return `${g.steps} steps of ${fmt(g.step_length, 3)} m, ${fmt(g.step_period, 2)} s each`;
  if (r.footsteps) return `${r.footsteps.length} footprints`;
  return "";
}

function renderHeader(root, plan, state) {
  const r = plan.request || {};
  root.appendChild(el("p", { class: "crumbs" }, el("a", { href: "#/" }, "← All plans")));
  root.appendChild(el("h1", {}, "Plan ", el("code", { class: "plan-id" }, plan.id), " ", statusBadge(plan.status)));
  const facts = el("dl", { class: "facts" });
  const add = (k, v) => facts.append(el("dt", {}, k), el("dd", {}, v));
  add("Robot", r.robot || "—");
  add("Method", r.method || "—");
  add("Gait", planSummary(plan) || "—");
  if (r.options) add("Options", `dt ${r.options.dt} s, at most ${r.options.max_iterations} iterations, index ${r.options.index}, baseline knee bend ${r.options.baseline_knee_bend_deg}°`);
  add("Created", fmtTime(plan.created_at));
  add("Started", fmtTime(plan.started_at));
  add("Finished", fmtTime(plan.finished_at));
  if (plan.planner_version) add("Planner", plan.planner_version);
  root.appendChild(facts);
  if (plan.error) {
    const msg = typeof plan.error === "string" ? plan.error : plan.error.message || plan.error.detail || JSON.stringify(plan.error);
    const what = plan.status === "cancelled" ? "Cancelled" : plan.status === "failed" ? "Planning failed" : "Note";
    root.appendChild(el("p", { class: "error", role: "alert", id: "plan-error" }, `${what}: ${msg}`));
  }
  const links = el("nav", { class: "downloads", "aria-label": "Downloads" });
  if (plan.status === "succeeded") {
    links.append(
      el("a", { href: trajectoryUrl(plan.id, "csv"), download: `${plan.id}.csv`, id: "dl-csv" }, "Trajectory CSV"),
      el("a", { href: trajectoryUrl(plan.id, "json"), download: `${plan.id}.json`, id: "dl-json" }, "Trajectory JSON"),
    );
    if (plan.metrics && plan.metrics.baseline) {
      links.append(
        el("a", { href: trajectoryUrl(plan.id, "csv", "baseline"), download: `${plan.id}-baseline.csv` }, "Baseline CSV"),
        el("a", { href: trajectoryUrl(plan.id, "json", "baseline"), download: `${plan.id}-baseline.json` }, "Baseline JSON"),
      );
    }
    links.append(el("a", { href: `${API}/plans/${plan.id}/iterations` }, "Iterations JSON"));
  }
  links.append(el("a", { href: `${API}/plans/${plan.id}` }, "Plan JSON"), el("a", { href: "/docs" }, "API docs"));
  root.appendChild(links);
}

// ---------------------------------------------------------------- live progress

function watchProgress(root, plan, state) {
  const box = el("section", { id: "progress", class: "progress-box", "aria-live": "polite" });
  const stage = el("span", { id: "progress-stage" }, "—");
  const iter = el("span", { id: "progress-iteration" }, "—");
  const err = el("span", { id: "progress-zmp" }, "—");
  const statusEl = el("span", { id: "progress-status" }, plan.status);
  const bar = el("progress", { id: "progress-bar", max: "1", value: "0", "aria-label": "Iterations done" });
  const cancel = el("button", { type: "button", id: "cancel-plan" }, "Cancel plan");
  box.append(
    el("h2", {}, "Progress"),
    el("dl", { class: "facts" },
      el("dt", {}, "Status"), el("dd", {}, statusEl),
      el("dt", {}, "Stage"), el("dd", {}, stage),
      el("dt", {}, "Iteration"), el("dd", {}, iter),
      el("dt", {}, "ZMP error RMS"), el("dd", {}, err)),
    bar, cancel);
  root.appendChild(box);
  cancel.addEventListener("click", async () => {
    cancel.disabled = true;
    try { await cancelPlan(plan.id); } catch (e) { cancel.disabled = false; statusEl.textContent = `cancel failed: ${e.message}`; }
  });

  const show = (p) => {
    if (!p) return;
    if (p.stage) stage.textContent = p.stage.replace(/_/g, " ");
    if (typeof p.iteration === "number") {
      iter.textContent = `${p.iteration} of at most ${p.max_iterations ?? "?"}`;
      if (p.max_iterations > 0) bar.value = Math.min(1, p.iteration / p.max_iterations);
    }
    if (typeof p.zmp_error_rms_m === "number") err.textContent = `${(p.zmp_error_rms_m * 1000).toFixed(3)} mm`;
  };
  show(plan.progress);

  let finished = false;
  const finish = () => {
    if (finished || state.destroyed) return;
    finished = true;
    if (state.es) { state.es.close(); state.es = null; }
    load(root, plan.id, state).catch((e) => root.appendChild(el("p", { class: "error" }, e.message)));
  };
  const onData = (ev) => {
    let d;
    try { d = JSON.parse(ev.data); } catch { return; }
    if (!d || typeof d !== "object") return;
    const status = d.status || (d.plan && d.plan.status);
    const progress = d.progress || (d.stage ? d : null);
    if (status) { statusEl.textContent = status; statusEl.className = `badge status-${status}`; }
    show(progress);
    if (TERMINAL.has(status) || ev.type === "end" || ev.type === "done") finish();
  };
  // poll as a fallback when the event stream is unavailable or ends without a status
  const poll = async () => {
    if (finished || state.destroyed) return;
    try {
      const p = await getPlan(plan.id);
      statusEl.textContent = p.status;
      show(p.progress);
      if (TERMINAL.has(p.status)) return finish();
    } catch { /* try again */ }
    state.pollTimer = setTimeout(poll, 1000);
  };
  // EventSource cannot send an Authorization header: with a token, poll instead.
  if (typeof EventSource === "undefined" || getToken()) return poll();
  const es = new EventSource(eventsUrl(plan.id));
  state.es = es;
  es.onmessage = onData;
  for (const name of ["progress", "status", "state", "end", "done", "finished", "final", "succeeded", "failed", "cancelled"]) {
    es.addEventListener(name, onData);
  }
  es.onerror = () => {
    // the stream closed (plan finished) or cannot be had: ask the plan itself
    if (state.es) { state.es.close(); state.es = null; }
    poll();
  };
}

// ---------------------------------------------------------------- Table I

/** [label, key, unit, scale, decimals, compare]: `compare` rows get a relative change. */
const METRIC_ROWS = [
  ["Energy per walking cycle", "energy_per_cycle_j", "J", 1, 2, true],
  ["  Joule part", "joule_energy_per_cycle_j", "J", 1, 2, true],
  ["  Mechanical part", "mechanical_energy_per_cycle_j", "J", 1, 2, true],
  ["  at motor constant c/2", "energy_per_cycle_half_c_j", "J", 1, 2, true],
  ["  at motor constant 2c", "energy_per_cycle_double_c_j", "J", 1, 2, true],
  // One row per joint (metrics.joint_energy_per_cycle_j: joint name -> J); see jointRows.
  ["  Joint", "joint_energy_per_cycle_j", "J", 1, 3, true],
  ["Knee torque RMS", "knee_torque_rms_nm", "N m", 1, 3, true],
  ["Knee torque peak", "knee_torque_peak_nm", "N m", 1, 3, true],
  ["KSI mean", "ksi_mean", "", 1, 3, true],
  ["KTI mean", "kti_mean", "", 1, 3, true],
  ["Smallest stance-knee bend", "knee_bend_min_deg", "deg", 1, 2, false],
  ["Largest waist roll", "waist_roll_max_deg", "deg", 1, 2, false],
  // DESIGN 1.4a: a rolling plan keeps the cheaper of two swing paths
  ["Swing path", "swing_path", "", null, 0, false],
  ["Stance time with knee straight", "knee_straight_fraction", "%", 100, 1, false],
  ["Straight-knee spells per cycle", "knee_straight_spells_per_cycle", "", 1, 2, false],
  ["Waist height min", "waist_height_min_m", "mm", 1000, 1, false],
  ["Waist height max", "waist_height_max_m", "mm", 1000, 1, false],
  ["ZMP error RMS", "zmp_error_rms_m", "mm", 1000, 3, true],
  ["ZMP error max", "zmp_error_max_m", "mm", 1000, 3, true],
  ["Smallest ZMP margin to the support polygon's edge", "zmp_margin_min_m", "mm", 1000, 2, false],
  ["Largest torque / effort limit", "torque_limit_ratio_max", "", 1, 3, false],
  // DESIGN 1.5: the worst joint's demand over its drive's capability; per joint in #drives
  ["Motor peak torque / stall or gearhead rating", "motor_peak_torque_ratio", "", 1, 3, false],
  ["Motor RMS torque / continuous rating", "motor_rms_torque_ratio", "", 1, 3, false],
  ["Motor voltage / supply", "motor_voltage_ratio", "", 1, 3, false],
  ["Largest motor voltage", "motor_voltage_max_v", "V", 1, 2, false],
  ["Friction coefficient required", "friction_required", "", 1, 3, false],
  ["Iterations", "iterations", "", 1, 0, false],
  ["Stop reason", "stop_reason", "", null, 0, false],
  ["Samples", "samples", "", 1, 0, false],
  ["Duration", "duration_s", "s", 1, 2, false],
  ["Compute time", "compute_s", "s", 1, 3, false],
];

/** METRIC_ROWS with the per-joint energy row expanded into one row per joint, keyed
 * `joint_energy_per_cycle_j.<name>` (read by `valueAt`). */
function jointRows(m, rows) {
  const out = [];
  for (const r of rows) {
    if (r[1] !== "joint_energy_per_cycle_j") { out.push(r); continue; }
    const joints = m.joint_energy_per_cycle_j || {};
    for (const name of Object.keys(joints)) out.push([`  ${name}`, [r[1], name], ...r.slice(2)]);
  }
  return out;
}

function valueAt(metrics, key) {
  if (!metrics) return undefined;
  return Array.isArray(key) ? (metrics[key[0]] || {})[key[1]] : metrics[key];
}

function cell(v, scale, digits) {
  if (scale === null) return v === undefined || v === null ? "—" : String(v);
  return typeof v === "number" ? (v * scale).toFixed(digits) : "—";
}

function renderMetrics(root, plan) {
  const m = plan.metrics;
  if (!m) return;
  const b = m.baseline;
  const sec = el("section", { id: "metrics" });
  sec.appendChild(el("h2", {}, b ? "Straight-leg against its baseline (Table I)" : "Metrics"));
  const saving = energySaving(m);
  if (b) {
    sec.appendChild(el("p", { class: "lede" },
      `Baseline: constant COG height, the robot standing with knees bent ${fmt(m.baseline_knee_bend_deg, 0)}°. `,
      saving === null ? "" : el("strong", { id: "energy-saving" }, `Energy per cycle ${saving >= 0 ? "−" : "+"}${Math.abs(saving * 100).toFixed(1)} % against the baseline.`)));
  }
  const table = el("table", { class: "metrics" });
  const head = el("tr", {}, el("th", { scope: "col" }, "Quantity (unit)"),
    el("th", { scope: "col" }, plan.request && plan.request.method === "constant_height" ? "Constant height" : "Straight-leg"));
  if (b) head.append(el("th", { scope: "col" }, `Baseline (${fmt(m.baseline_knee_bend_deg, 0)}° knees)`), el("th", { scope: "col" }, "Change"));
  table.appendChild(el("thead", {}, head));
  const body = el("tbody");
  for (const [label, key, unit, scale, digits, compare] of jointRows(m, METRIC_ROWS)) {
    const row = el("tr", {}, el("th", { scope: "row" }, label.trim() + (unit ? ` (${unit})` : "")), el("td", { class: "num" }, cell(valueAt(m, key), scale, digits)));
    if (label.startsWith("  ")) row.classList.add("sub");
    if (b) {
      row.append(el("td", { class: "num" }, cell(valueAt(b, key), scale, digits)));
      const a = valueAt(m, key), c = valueAt(b, key);
      row.append(el("td", { class: "num" }, compare && typeof a === "number" && typeof c === "number" && c !== 0
        ? `${a >= c ? "+" : "−"}${Math.abs((a / c - 1) * 100).toFixed(1)} %` : ""));
    }
    body.appendChild(row);
  }
  table.appendChild(body);
  sec.appendChild(el("div", { class: "table-scroll" }, table));
  root.appendChild(sec);
}

// ---------------------------------------------------------------- drives

/** [heading, demand key, capability key, ratio key, decimals] of one drive rating
 * (metrics.joint_drive entries, DESIGN 1.5). */
const DRIVE_COLUMNS = [
  ["Peak torque (N m)", "peak_torque_nm", "peak_torque_capability_nm", "peak_torque_ratio", 3],
  ["RMS torque (N m)", "rms_torque_nm", "rms_torque_capability_nm", "rms_torque_ratio", 3],
  ["Speed (rad/s)", "speed_max_rad_s", "no_load_speed_rad_s", "speed_ratio", 2],
  ["Voltage (V)", "voltage_max_v", "supply_voltage_v", "voltage_ratio", 2],
];

/** Each joint's drive demand against its rating, for the plan and its baseline. */
function renderDrives(root, plan) {
  const m = plan.metrics;
  if (!m || !Array.isArray(m.joint_drive)) return;
  const sec = el("section", { id: "drives" });
  sec.appendChild(el("h2", {}, "Drives per joint"));
  sec.appendChild(el("p", { class: "lede" },
    "Demand against rating: peak motor torque (τ + J_m G² q̈, over the plan) against min(stall torque K_t U / R · G · η, gearhead intermittent rating); RMS over the walking cycle against min(rated torque · G · η, gearhead continuous rating); peak speed against the no-load speed; peak voltage R I + K_t G ω against the supply. A plan with any ratio above 1 fails."));
  const parts = [["Straight-leg", m.joint_drive]];
  if (plan.request && plan.request.method === "constant_height") parts[0][0] = "Constant height";
  if (m.baseline && Array.isArray(m.baseline.joint_drive)) parts.push(["Baseline", m.baseline.joint_drive]);
  for (const [title, joints] of parts) {
    const table = el("table", { class: "metrics drives" });
    const head = el("tr", {}, el("th", { scope: "col" }, `${title}: joint`));
    for (const [h] of DRIVE_COLUMNS) head.append(el("th", { scope: "col" }, h), el("th", { scope: "col" }, "rating"), el("th", { scope: "col" }, "ratio"));
    table.appendChild(el("thead", {}, head));
    const body = el("tbody");
    for (const j of joints) {
      const row = el("tr", {}, el("th", { scope: "row" }, j.joint));
      for (const [, demand, cap, ratio, digits] of DRIVE_COLUMNS) {
        row.append(el("td", { class: "num" }, cell(j[demand], 1, digits)), el("td", { class: "num" }, cell(j[cap], 1, digits)), el("td", { class: "num" }, cell(j[ratio], 1, 3)));
      }
      body.appendChild(row);
    }
    table.appendChild(body);
    sec.appendChild(el("div", { class: "table-scroll" }, table));
  }
  root.appendChild(sec);
}

// ---------------------------------------------------------------- animation

function renderAnimation(root, plan, traj, base, desc, state) {
  const sec = el("section", { id: "animation" });
  sec.appendChild(el("h2", {}, "Side view"));
  root.appendChild(sec);
  if (!legLengthsKnown(desc)) {
    sec.appendChild(el("p", { class: "error" }, "The robot model gives no thigh and shank lengths, so the stick figure cannot be drawn."));
  }
  const samples = traj.samples;
  const tStart = Math.min(samples[0].t, base ? base.samples[0].t : Infinity);
  const tEnd = Math.max(samples[samples.length - 1].t, base ? base.samples[base.samples.length - 1].t : -Infinity);
  const controls = el("div", { class: "anim-controls" });
  const play = el("button", { type: "button", id: "anim-play", "aria-pressed": "false" }, "Play");
  const scrub = el("input", { type: "range", id: "anim-scrubber", min: tStart, max: tEnd, step: traj.dt || 0.005, value: tStart });
  const readout = el("output", { id: "anim-time", for: "anim-scrubber" }, `${tStart.toFixed(2)} s`);
  const speed = el("select", { id: "anim-speed" });
  for (const v of [0.25, 0.5, 1, 2, 4]) speed.appendChild(el("option", { value: v, ...(v === 1 ? { selected: "" } : {}) }, `${v}×`));
  controls.append(play,
    el("label", { for: "anim-scrubber", class: "scrub-label" }, "Time"), scrub, readout,
    el("label", { for: "anim-speed" }, "Speed"), speed);
  sec.appendChild(controls);
  const walkers = el("div", { class: "walkers" });
  sec.appendChild(walkers);
  // The front view (DESIGN 1.4a): the waist roll and the lateral sway of the same
  // samples, baseline and plan side by side.
  sec.appendChild(el("h3", { id: "front-view-title" }, "Front view"));
  const fronts = el("div", { class: "walkers", id: "front-view" });
  sec.appendChild(fronts);
  const figures = [];
  if (legLengthsKnown(desc)) {
    const ch = plan.request && plan.request.method === "constant_height";
    const planTitle = ch ? "Constant height" : "Straight-leg";
    for (const [box, view] of [[walkers, "side"], [fronts, "front"]]) {
      if (base) figures.push(createWalker(box, { traj: base, desc, view, title: "Baseline", note: "constant COG height, bent knees" }));
      figures.push(createWalker(box, { traj, desc, view, title: planTitle, note: ch ? "" : "up-and-down waist, stretched knees" }));
    }
  }

  let t = tStart;
  const setTime = (nt) => {
    t = Math.min(tEnd, Math.max(tStart, nt));
    scrub.value = String(t);
    readout.textContent = `${t.toFixed(2)} s`;
    for (const f of figures) f.setTime(t);
    for (const p of state.plots) p.setCursor(t);
  };
  state.setTime = setTime;
  scrub.addEventListener("input", () => { stop(); setTime(Number(scrub.value)); });
  let last = null;
  const frame = (now) => {
    if (state.destroyed) return;
    if (last !== null) {
      const nt = t + ((now - last) / 1000) * Number(speed.value);
      if (nt >= tEnd) { setTime(tEnd); stop(); return; }
      setTime(nt);
    }
    last = now;
    state.raf = requestAnimationFrame(frame);
  };
  const stop = () => {
    if (state.raf) cancelAnimationFrame(state.raf);
    state.raf = null;
    last = null;
    play.textContent = "Play";
    play.setAttribute("aria-pressed", "false");
  };
  play.addEventListener("click", () => {
    if (state.raf) return stop();
    if (t >= tEnd) setTime(tStart);
    play.textContent = "Pause";
    play.setAttribute("aria-pressed", "true");
    state.raf = requestAnimationFrame(frame);
  });
  state.initialTime = tStart;
}

// ---------------------------------------------------------------- plots

const series = (traj, f) => traj.samples.map((s) => [s.t, f(s)]);

function footprintPolygons(traj, desc) {
  const seen = new Map();
  const hl = desc.foot.length / 2, hw = desc.foot.width / 2;
  for (const s of traj.samples) {
    for (const side of ["left", "right"]) {
      if (!(s.support === "double" || s.support === side)) continue;
      const f = s.feet[side];
      const key = `${side}:${Math.round(f[0] * 2000)}:${Math.round(f[1] * 2000)}:${Math.round(f[5] * 200)}`;
      if (seen.has(key)) continue;
      const c = rotateRpy([0, 0, f[5]], [desc.foot.centerOffsetX, 0, 0]);
      const corners = [[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]].map(([dx, dy]) => {
        const r = rotateRpy([0, 0, f[5]], [dx, dy, 0]);
        return [f[0] + c[0] + r[0], f[1] + c[1] + r[1]];
      });
      seen.set(key, { side, corners });
    }
  }
  const list = [...seen.values()];
  return {
    left: list.filter((p) => p.side === "left").map((p) => p.corners),
    right: list.filter((p) => p.side === "right").map((p) => p.corners),
  };
}

function sampleAt(traj, t) {
  const dt = traj.dt || 0.005;
  const i = Math.min(traj.samples.length - 1, Math.max(0, Math.round((t - traj.samples[0].t) / dt)));
  return traj.samples[i];
}

function renderPlots(root, plan, traj, base, iters, desc, state) {
  const sec = el("section", { id: "plots" });
  sec.appendChild(el("h2", {}, "Figures"));
  const grid = el("div", { class: "plot-grid" });
  sec.appendChild(grid);
  root.appendChild(sec);
  const straight = !(plan.request && plan.request.method === "constant_height");
  const planName = straight ? "straight-leg" : "constant height";
  const add = (opts) => state.plots.push(createPlot(grid, { cursor: "vertical", ...opts }));
  const T = { label: "time", unit: "s" };

  // Figs. 3, 12: top view
  const fp = footprintPolygons(traj, desc);
  add({
    id: "fig-footprints", title: "Top view: footprints, COG and ZMP", caption: "(Figs. 3, 12)",
    x: { label: "x", unit: "m" }, y: { label: "y", unit: "m" }, equal: true,
    polygons: [
      { name: "left footprints", polygons: fp.left, fill: "rgba(27,95,191,0.10)", stroke: COLORS.left },
      { name: "right footprints", polygons: fp.right, fill: "rgba(192,57,43,0.10)", stroke: COLORS.right },
    ],
    series: [
      { name: "ZMP reference", points: traj.samples.map((s) => [s.zmp_ref[0], s.zmp_ref[1]]), color: COLORS.ref, dash: "5 3" },
      { name: `ZMP (${planName})`, points: traj.samples.map((s) => [s.zmp[0], s.zmp[1]]), color: "#8e44ad", width: 1.2 },
      { name: `COG (${planName})`, points: traj.samples.map((s) => [s.cog[0], s.cog[1]]), color: COLORS.cog, width: 2 },
    ],
    cursor: (t) => {
      const s = sampleAt(traj, t);
      return [{ x: s.cog[0], y: s.cog[1], color: COLORS.cog }, { x: s.zmp[0], y: s.zmp[1], color: "#8e44ad" }];
    },
  });

  // Fig. 10: waist height
  add({
    id: "fig-waist", title: "Waist height", caption: "(Fig. 10)", x: T, y: { label: "waist z", unit: "mm" },
    series: [
      base && { name: "baseline", points: series(base, (s) => s.waist[2] * 1000), color: COLORS.baseline, dash: "6 3" },
      { name: planName, points: series(traj, (s) => s.waist[2] * 1000), color: COLORS.plan },
    ],
  });

  // the waist roll (DESIGN 1.4a; 0 at the paper's fixed attitude)
  add({
    id: "fig-waist-roll", title: "Waist roll", caption: "(towards the stance leg with waist_roll unload_hip; 0 = upright)",
    x: T, y: { label: "waist roll", unit: "deg" },
    series: [
      base && { name: "baseline", points: series(base, (s) => s.waist[3] * DEG), color: COLORS.baseline, dash: "6 3" },
      { name: planName, points: series(traj, (s) => s.waist[3] * DEG), color: COLORS.plan },
    ],
  });

  // waist height over the iterations
  const withTrace = iters.plan.filter((r) => Array.isArray(r.waist_height_trace_m) && r.waist_height_trace_m.length);
  if (withTrace.length) {
    const pick = pickIterations(withTrace, 6);
    const t0 = traj.samples[0].t;
    add({
      id: "fig-waist-iterations", title: "Waist height over the iterations", caption: `(${planName}, ${withTrace.length} iterations)`,
      x: T, y: { label: "waist z", unit: "mm" },
      series: pick.map((r, k) => ({
        name: `iteration ${r.iteration}`,
        points: r.waist_height_trace_m.map((z, j) => [t0 + j * (r.waist_height_trace_dt_s || traj.dt), z * 1000]),
        color: shade(k, pick.length), width: k === pick.length - 1 ? 2 : 1.2,
      })),
    });
  } else {
    grid.appendChild(el("p", { class: "note", id: "fig-waist-iterations-missing" }, "No waist-height traces in the iteration history."));
  }

  // Fig. 11: knee angle
  // the knee's bend in the canonical convention (0 = straight, positive = bent):
  // q_model = axis_sign * q_canonical
  const knee = (tr, side) => {
    const { kneeIndex, kneeSign } = desc.legs[side];
    return kneeIndex >= 0 ? series(tr, (s) => kneeSign * s.q[kneeIndex] * DEG) : [];
  };
  const legSeries = (f, label) => [
    base && { name: `baseline, left ${label}`, points: f(base, "left"), color: COLORS.leftBase, dash: "6 3" },
    base && { name: `baseline, right ${label}`, points: f(base, "right"), color: COLORS.rightBase, dash: "6 3" },
    { name: `${planName}, left ${label}`, points: f(traj, "left"), color: COLORS.left },
    { name: `${planName}, right ${label}`, points: f(traj, "right"), color: COLORS.right },
  ];
  add({
    id: "fig-knee", title: "Knee angle per leg", caption: `(Fig. 11; 0 = straight; joints ${desc.legs.left.knee}, ${desc.legs.right.knee})`,
    x: T, y: { label: "knee bend", unit: "deg" }, series: legSeries(knee, "knee"),
  });

  // Fig. 12: ZMP against reference
  for (const [axis, k] of [["x", 0], ["y", 1]]) {
    add({
      id: `fig-zmp-${axis}`, title: `ZMP against its reference, ${axis}`, caption: "(Fig. 12)",
      x: T, y: { label: `ZMP ${axis}`, unit: "m" },
      series: [
        { name: "reference", points: series(traj, (s) => s.zmp_ref[k]), color: COLORS.ref, dash: "5 3", width: 2 },
        base && { name: "baseline (multi-body)", points: series(base, (s) => s.zmp[k]), color: COLORS.baseline, width: 1.1 },
        { name: `${planName} (multi-body)`, points: series(traj, (s) => s.zmp[k]), color: COLORS.plan, width: 1.3 },
      ],
    });
  }

  // Fig. 13: power
  add({
    id: "fig-power", title: "Total electrical power", caption: "(Fig. 13)", x: T, y: { label: "power", unit: "W" },
    series: [
      base && { name: "baseline", points: series(base, (s) => s.power), color: COLORS.baseline, dash: "6 3" },
      { name: planName, points: series(traj, (s) => s.power), color: COLORS.plan },
    ],
  });

  // Figs. 14, 15: KSI, KTI (null for a swinging leg: gaps)
  const idx = (key) => (tr, side) => series(tr, (s) => (s[key] && typeof s[key][side] === "number" ? s[key][side] : null));
  add({ id: "fig-ksi", title: "Knee Stretch Index", caption: "(Eq. 17, Fig. 14; stance legs)", x: T, y: { label: "KSI", unit: "" }, series: legSeries(idx("ksi"), "KSI") });
  add({ id: "fig-kti", title: "Knee Torque Index", caption: "(Eq. 18, Fig. 15; stance legs)", x: T, y: { label: "KTI", unit: "" }, series: legSeries(idx("kti"), "KTI") });

  // Fig. 16: knee torque
  const torque = (tr, side) => desc.legs[side].kneeIndex >= 0 ? series(tr, (s) => s.tau[desc.legs[side].kneeIndex]) : [];
  add({ id: "fig-knee-torque", title: "Knee torque", caption: "(Fig. 16)", x: T, y: { label: "knee torque", unit: "N m" }, series: legSeries(torque, "knee") });

  // convergence
  const conv = (list) => list.filter((r) => typeof r.zmp_error_rms_m === "number" && r.zmp_error_rms_m > 0).map((r) => [r.iteration, r.zmp_error_rms_m * 1000]);
  add({
    id: "fig-convergence", title: "Convergence: ZMP error RMS per iteration", caption: "(multi-body ZMP against the reference)",
    x: { label: "iteration", unit: "" }, y: { label: "ZMP error RMS", unit: "mm", log: true }, cursor: null,
    series: [
      iters.baseline.length && { name: "baseline", points: conv(iters.baseline), color: COLORS.baseline, markers: true, dash: "6 3" },
      { name: planName, points: conv(iters.plan), color: COLORS.plan, markers: true },
    ],
  });

  if (state.setTime) state.setTime(state.initialTime);
}

function pickIterations(list, n) {
  if (list.length <= n) return list;
  const out = new Set([0, 1, list.length - 1]);
  for (let k = 1; out.size < n; k++) out.add(Math.round((k * (list.length - 1)) / (n - 2)) % list.length);
  return [...out].sort((a, b) => a - b).map((i) => list[i]);
}

function shade(k, n) {
  // light to dark blue: later iterations darker
  const f = n <= 1 ? 1 : k / (n - 1);
  const l = 78 - f * 52;
  return `hsl(214 70% ${l}%)`;
}

export { ApiError };
