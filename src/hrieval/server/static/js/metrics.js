// Reading the JSON carried by /hrieval/plan_metrics and /hrieval/loop_state (docs/topics.md), and
// formatting its numbers for people. Shared by the phone app and the dashboard.

// PlanStatus numbers (OMPL's PlannerStatus), for producers that send the number.
const STATUS_NAMES = [
  "UNKNOWN", "INVALID_START", "INVALID_GOAL", "UNRECOGNIZED_GOAL_TYPE", "TIMEOUT",
  "APPROXIMATE", "EXACT", "CRASH", "ABORT", "INFEASIBLE",
];

// Canonical field -> accepted names, first match wins (the canonical name is listed first).
const ALIASES = {
  iteration: ["iteration", "iter", "sequence", "execution_sequence"],
  mode: ["mode"],
  planner: ["planner", "planner_name"],
  experiment: ["experiment", "scenario"],
  status: ["status"],
  reason: ["reason"],
  planning_time_s: ["planning_time_s", "time_s", "T", "planning_time", "total_time_s"],
  length: ["length", "path_length", "length_rad"],
  tcp_length_m: ["tcp_length_m", "cartesian_length_m"],
  smoothness: ["smoothness", "path_smoothness"],
  clearance_mean_m: ["clearance_mean_m", "clearance_mean", "clearance"],
  clearance_min_m: ["clearance_min_m", "clearance_min"],
  min_separation_m: ["min_separation_m", "min_separation", "separation_min_m"],
  tpix: ["tpix", "TPIx"],
};

function pick(record, names) {
  for (const name of names) {
    if (record[name] !== undefined && record[name] !== null) return record[name];
  }
  return undefined;
}

/** Parse a std_msgs/String whose data is JSON; returns {} for anything unreadable. */
export function parseJsonString(msg) {
  try {
    const value = JSON.parse(msg && typeof msg.data === "string" ? msg.data : "{}");
    return value && typeof value === "object" && !Array.isArray(value) ? value : {};
  } catch {
    return {};
  }
}

/** The canonical plan record of one /hrieval/plan_metrics message (missing figures are undefined). */
export function planRecord(msg) {
  const raw = parseJsonString(msg);
  const flat = { ...(raw.metrics && typeof raw.metrics === "object" ? raw.metrics : {}), ...raw };
  const plan = { raw };
  for (const [field, names] of Object.entries(ALIASES)) plan[field] = pick(flat, names);
  plan.times_s = flat.times_s && typeof flat.times_s === "object" ? flat.times_s : undefined;
  let time = plan.planning_time_s;
  if (time && typeof time === "object") time = time.total ?? time.T; // {"total", "plan", ...}
  if (time === undefined && plan.times_s) time = plan.times_s.T ?? plan.times_s.total; // live records: ppt, it, st, pt, T
  plan.planning_time_s = time;
  if (plan.min_separation_m === undefined && flat.safety && typeof flat.safety === "object") {
    const figures = flat.safety.figures ?? flat.safety; // the live loop's PlanSafety
    plan.min_separation_m = pick(figures, ALIASES.min_separation_m);
  }
  plan.status = statusName(plan.status, flat.solved);
  plan.mode = modeName(plan.mode);
  return plan;
}

/** The canonical loop state of one /hrieval/loop_state message. */
export function loopState(msg) {
  const raw = parseJsonString(msg);
  return {
    raw,
    mode: modeName(raw.mode),
    iteration: pick(raw, ALIASES.iteration),
    planner: pick(raw, ALIASES.planner),
    experiment: pick(raw, ALIASES.experiment),
    status: raw.status === undefined ? undefined : String(raw.status),
  };
}

export function statusName(status, solved) {
  if (typeof status === "number") return STATUS_NAMES[status] ?? String(status);
  if (typeof status === "string" && status) return status.toUpperCase().replace(/[\s-]+/g, "_");
  if (solved === true) return "EXACT";
  if (solved === false) return "FAILED";
  return undefined;
}

/** "tracking" (Algorithm 1 mode 1) or "reaching" (mode 2); other text is passed through. */
export function modeName(mode) {
  if (mode === 1 || mode === "1") return "tracking";
  if (mode === 2 || mode === "2") return "reaching";
  return mode === undefined || mode === null || mode === "" ? undefined : String(mode);
}

export function modeLabel(mode) {
  if (mode === "tracking") return "Mode 1 · tracking";
  if (mode === "reaching") return "Mode 2 · reaching";
  return mode ?? "–";
}

export function isSolved(status) {
  return status === "EXACT" || status === "SOLVED" || status === "SUCCESS";
}

const finite = (x) => typeof x === "number" && Number.isFinite(x);

/** Seconds as "21 ms" / "1.42 s". */
export function fmtTime(s) {
  if (!finite(s)) return "–";
  if (Math.abs(s) < 1) return `${(s * 1000).toFixed(s < 0.01 ? 1 : 0)} ms`;
  return `${s.toFixed(2)} s`;
}

/** Metres as "12.3 cm" (below 1 m) or "1.23 m". */
export function fmtMetres(m) {
  if (!finite(m)) return "–";
  return Math.abs(m) < 1 ? `${(m * 100).toFixed(1)} cm` : `${m.toFixed(2)} m`;
}

/** A plain number with `digits` decimals, "–" when missing. */
export function fmtNumber(x, digits = 2, unit = "") {
  if (!finite(x)) return "–";
  return unit ? `${x.toFixed(digits)} ${unit}` : x.toFixed(digits);
}
