// The submit form for a regular gait: every field of PlanRequest's `gait` and
// `options`, defaults filled in (the values of `request::defaults` in the Rust code),
// the API's validation errors shown beside the field they name.

import { submitPlan, listRobots, getRobot, itemsOf, ApiError } from "./api.js";
import { describeRobot } from "./robot.js";
import { el, clear } from "./dom.js";

/** Gait fields: [name, label, unit, default, step, hint]. A null default leaves the
 * field empty so the service picks its own (robot-dependent) default. */
const GAIT_FIELDS = [
  ["steps", "Steps", "", 10, "1", "footsteps, first and last half steps included"],
  ["step_length", "Step length", "m", 0.05, "any", "forward distance between successive footprints"],
  ["step_width", "Step width", "m", null, "any", "lateral distance between sole centres; empty = the robot's hip spacing"],
  ["step_period", "Step period", "s", 2.0, "any", "one step, single plus double support"],
  ["double_support_ratio", "Double-support ratio", "", 0.2, "any", "share of the step period in double support, (0, 1)"],
  ["swing_height", "Swing height", "m", 0.02, "any", "peak sole lift of the swing foot"],
  ["turn_per_step", "Turn per step", "rad", 0.0, "any", "heading change per step"],
];

/** Option fields: [name, label, unit, default, step, hint, applies]. `applies` is
 * where an option applies (DESIGN 1.4): "straight_leg" (straight-leg plans only) or
 * "index" (straight-leg plans with `height_search: index` only) or "unload_hip"
 * (plans with `waist_roll: unload_hip` only, DESIGN 1.4a); the form shows and
 * sends such a field only there, since the service rejects it elsewhere. */
const OPTION_FIELDS = [
  ["dt", "Sample period dt", "s", 0.005, "any", ""],
  ["max_iterations", "Max iterations", "", 100, "1", "outer iterations at most (the paper: 100)"],
  ["tolerance", "Tolerance", "m", 0.001, "any", "convergence threshold on the sum of |e_g|"],
  ["com_height", "COG height", "m", null, "any", "empty = the robot standing with the baseline knee bend"],
  ["baseline_knee_bend_deg", "Baseline knee bend", "deg", 40, "any", "knee bend that sets the baseline's COG height"],
  ["height_search", "Height search", "", "index", ["index", "reach"], "index: the paper's search (ΔP_min, −ΔH, Eq. 19); reach: a smooth envelope below the Eq. 21 reach cap", "straight_leg"],
  ["index", "Knee index", "", "ksi", ["ksi", "kti"], "index that drives the waist height (Eq. 17 KSI or Eq. 18 KTI)", "index"],
  ["knee_accel_limit", "Knee acceleration limit", "rad/s²", 500, "any", "every knee, stance and swing", "straight_leg"],
  ["knee_jerk_limit", "Knee jerk limit", "rad/s³", 10000, "any", "every knee; no acceleration step between samples", "straight_leg"],
  ["smoothing", "First-loop smoothing", "", "correction", ["correction", "paper"], "correction: no ZMP bias; paper: Eq. 15 as written"],
  ["smoothing_k", "Smoothing k", "", 0.05, "any", "k of Eq. 15"],
  ["settle_s", "Settle time", "s", 1.0, "any", "initial and final double support"],
  ["ramp_s", "Home-posture ramp", "s", 0.0, "any", "0 = off"],
  ["zmp_sweep", "ZMP sweep", "m", 0.01, "any", "ZMP travel around the sole centre in single support"],
  ["circle_radius", "Search circle radius r", "m", null, "any", "ΔP_min search circle (Fig. 6), the initial per-sample step; empty = 0.01 L, L the leg length (hoap1: 0.002)", "index"],
  ["delta_h", "Waist lowering ΔH", "m", null, "any", "where the knee is straight; empty = 0.005 L (hoap1: 0.001)", "index"],
  ["zmp_error_threshold", "ZMP error threshold e_th", "m", null, "any", "empty = 0.01 L (hoap1: 0.002)", "index"],
  ["height_smoothing_k", "Height smoothing k", "", 1.0, "any", "k of Eq. 19 for the waist height field", "index"],
  ["waist_roll", "Waist roll", "", "fixed", ["fixed", "unload_hip"], "fixed: the paper's upright waist; unload_hip: roll towards the stance leg in single support to unload the stance hip (beyond the paper)"],
  ["waist_roll_limit_deg", "Waist roll limit", "deg", 15, "any", "largest roll; the swing leg's reach may cap it lower", "unload_hip"],
  ["waist_pitch_deg", "Waist pitch", "deg", 0, "any", "constant forward lean of pelvis and trunk, in [-20, 20] (0: the paper's upright waist; ROBOTIS's own OP3 walk leans 7)"],
];

export function fieldId(path) {
  return "f-" + path.replace(/[.[\]]+/g, "-").replace(/-$/, "");
}

function fieldRow(group, [name, label, unit, def, step, hint, applies]) {
  const path = `${group}.${name}`;
  const id = fieldId(path);
  const row = el("div", { class: "field", "data-field": path, ...(applies ? { "data-applies": applies } : {}) });
  const lab = el("label", { for: id }, label + (unit ? ` (${unit})` : ""));
  row.appendChild(lab);
  let input;
  if (Array.isArray(step)) {
    input = el("select", { id, name: path });
    for (const v of step) input.appendChild(el("option", { value: v, ...(v === def ? { selected: "" } : {}) }, v));
  } else {
    input = el("input", { id, name: path, type: "number", step, inputmode: step === "1" ? "numeric" : "decimal" });
    if (def !== null) input.value = String(def);
    else input.placeholder = "default";
  }
  const errId = id + "-error";
  const hintId = id + "-hint";
  input.setAttribute("aria-describedby", `${hintId} ${errId}`);
  row.appendChild(input);
  row.appendChild(el("small", { id: hintId, class: "hint" }, hint || ""));
  row.appendChild(el("p", { id: errId, class: "field-error", role: "alert" }));
  return row;
}

export async function renderForm(root, { onCreated }) {
  clear(root);
  root.appendChild(el("h1", {}, "New plan"));
  root.appendChild(el("p", { class: "lede" }, "A regular gait: the service plans the straight-legged pattern and its constant-height baseline with the same footsteps. Every field shows its default; a short gait (2–4 steps) finishes in seconds."));
  const form = el("form", { id: "plan-form", novalidate: "" });
  const summary = el("div", { id: "form-errors", class: "form-errors", role: "alert", tabindex: "-1", hidden: "" });
  form.appendChild(summary);

  const top = el("fieldset", {}, el("legend", {}, "Robot and method"));
  const robotRow = el("div", { class: "field", "data-field": "robot" },
    el("label", { for: "f-robot" }, "Robot"));
  const robotSelect = el("select", { id: "f-robot", name: "robot", "aria-describedby": "f-robot-error" },
    el("option", { value: "hoap1" }, "hoap1"));
  robotRow.appendChild(robotSelect);
  robotRow.appendChild(el("small", { class: "hint" }, "built-in or uploaded robot model"));
  robotRow.appendChild(el("p", { id: "f-robot-error", class: "field-error", role: "alert" }));
  top.appendChild(robotRow);
  const methodRow = el("div", { class: "field", "data-field": "method" },
    el("label", { for: "f-method" }, "Method"),
    el("select", { id: "f-method", name: "method", "aria-describedby": "f-method-error" },
      el("option", { value: "straight_leg", selected: "" }, "straight_leg (with its baseline)"),
      el("option", { value: "constant_height" }, "constant_height")),
    el("small", { class: "hint" }, "straight-legged walking (Sections III, IV) or the constant-height sway pattern"),
    el("p", { id: "f-method-error", class: "field-error", role: "alert" }));
  top.appendChild(methodRow);
  form.appendChild(top);

  const gaitSet = el("fieldset", {}, el("legend", {}, "Gait"));
  const gaitGrid = el("div", { class: "field-grid" });
  for (const f of GAIT_FIELDS) gaitGrid.appendChild(fieldRow("gait", f));
  gaitSet.appendChild(gaitGrid);
  form.appendChild(gaitSet);

  const optSet = el("details", { class: "options" }, el("summary", {}, "Planner options"));
  const optGrid = el("div", { class: "field-grid" });
  for (const f of OPTION_FIELDS) optGrid.appendChild(fieldRow("options", f));
  optSet.appendChild(optGrid);
  form.appendChild(optSet);

  // Each option only where it applies (DESIGN 1.4): hidden and not sent elsewhere.
  const methodSelect = form.querySelector("#f-method");
  const searchSelect = form.querySelector("#" + fieldId("options.height_search"));
  const rollSelect = form.querySelector("#" + fieldId("options.waist_roll"));
  function showApplicable() {
    const straight = methodSelect.value === "straight_leg";
    const index = straight && searchSelect.value === "index";
    const applies = { index, straight_leg: straight, unload_hip: rollSelect.value === "unload_hip" };
    for (const row of form.querySelectorAll(".field[data-applies]")) {
      const on = applies[row.dataset.applies];
      row.hidden = !on;
      const input = row.querySelector("input, select");
      if (input) input.disabled = !on;
    }
  }
  methodSelect.addEventListener("change", showApplicable);
  searchSelect.addEventListener("change", showApplicable);
  rollSelect.addEventListener("change", showApplicable);
  showApplicable();

  const submit = el("button", { type: "submit", id: "submit-plan", class: "primary" }, "Plan it");
  const status = el("span", { id: "form-status", class: "form-status", "aria-live": "polite" });
  form.appendChild(el("div", { class: "form-actions" }, submit, status));
  root.appendChild(form);

  // robots: fill the list and the robot's step width default
  const robotHints = new Map();
  try {
    const robots = itemsOf(await listRobots(), "robots");
    if (robots.length) {
      clear(robotSelect);
      for (const r of robots) {
        const name = typeof r === "string" ? r : r.name;
        robotSelect.appendChild(el("option", { value: name, ...(name === "hoap1" ? { selected: "" } : {}) }, name));
        if (typeof r === "object") robotHints.set(name, r);
      }
    }
  } catch (e) {
    status.textContent = `Could not list robots: ${e.message}`;
  }
  const widthInput = form.querySelector("#" + fieldId("gait.step_width"));
  async function robotChanged() {
    const name = robotSelect.value;
    let r = robotHints.get(name);
    try {
      if (!r || !r.legs) r = await getRobot(name);
    } catch { return; }
    const d = describeRobot(r);
    const hl = d.legs.left.hipInBase, hr = d.legs.right.hipInBase;
    widthInput.placeholder = hl && hr ? `default: hip spacing ${(hl[1] - hr[1]).toFixed(3)}` : "default: hip spacing";
  }
  robotSelect.addEventListener("change", robotChanged);
  robotChanged();

  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    clearErrors(form, summary);
    const { body, local } = collect(form);
    if (local.length) {
      showErrors(form, summary, local);
      return;
    }
    submit.disabled = true;
    status.textContent = "Submitting…";
    try {
      const plan = await submitPlan(body);
      status.textContent = `Queued plan ${plan.id}`;
      onCreated(plan);
    } catch (e) {
      status.textContent = "";
      const auth = e instanceof ApiError && (e.status === 401 || e.status === 403);
      if (e instanceof ApiError && e.fieldErrors.length && !auth) showErrors(form, summary, e.fieldErrors);
      else showErrors(form, summary, [{ field: "", reason: e.message }]);
    } finally {
      submit.disabled = false;
    }
  });
}

function collect(form) {
  const body = { gait: {}, options: {} };
  const local = [];
  for (const input of form.querySelectorAll("input, select")) {
    const path = input.name;
    if (!path || input.disabled) continue; // an option that does not apply
    const [group, key] = path.includes(".") ? path.split(".") : [null, path];
    let value;
    if (input.tagName === "SELECT") value = input.value;
    else {
      if (input.validity && input.validity.badInput) {
        local.push({ field: path, reason: "is not a number" });
        continue;
      }
      if (input.value.trim() === "") continue; // the service's default
      value = Number(input.value);
      if (!Number.isFinite(value)) {
        local.push({ field: path, reason: `is not a number: ${input.value}` });
        continue;
      }
    }
    if (group) body[group][key] = value;
    else body[key] = value;
  }
  return { body, local };
}

function clearErrors(form, summary) {
  for (const p of form.querySelectorAll(".field-error")) p.textContent = "";
  for (const f of form.querySelectorAll(".field.invalid")) f.classList.remove("invalid");
  for (const i of form.querySelectorAll("[aria-invalid]")) i.removeAttribute("aria-invalid");
  clear(summary);
  summary.hidden = true;
}

function showErrors(form, summary, errors) {
  const unplaced = [];
  let first = null;
  for (const { field, reason } of errors) {
    const row = field ? findRow(form, field) : null;
    if (!row) { unplaced.push({ field, reason }); continue; }
    row.classList.add("invalid");
    const input = row.querySelector("input, select");
    input.setAttribute("aria-invalid", "true");
    const p = row.querySelector(".field-error");
    p.textContent = p.textContent ? `${p.textContent}; ${reason}` : reason;
    // a field inside the collapsed options must be visible to be fixed
    const det = row.closest("details");
    if (det) det.open = true;
    if (!first) first = input;
  }
  if (unplaced.length || errors.length > 1) {
    summary.hidden = false;
    summary.appendChild(el("p", {}, "The service did not accept the request:"));
    const ul = el("ul");
    for (const { field, reason } of errors) ul.appendChild(el("li", {}, field ? `${field}: ${reason}` : reason));
    summary.appendChild(ul);
  }
  if (first) first.focus();
  else if (!summary.hidden) summary.focus();
}

/** The form row for an API field path; `gait.step_length` maps to its input, and a
 * path below a known field (`gait.steps[0]`) to that field. */
function findRow(form, field) {
  let path = field.replace(/^\//, "").replace(/\//g, ".");
  while (path) {
    const row = form.querySelector(`.field[data-field="${CSS.escape(path)}"]`);
    if (row) return row;
    const cut = Math.max(path.lastIndexOf("."), path.lastIndexOf("["));
    if (cut <= 0) break;
    path = path.slice(0, cut);
  }
  return null;
}
