// The live dashboard: plans and their metrics, TPIx per iteration, loop state, scene and joints,
// stored campaigns. Topics and the campaigns service are described in docs/topics.md.

import { Ros, pageToken, websocketUrl } from "/js/rosbridge.js";
import {
  fmtMetres, fmtNumber, fmtTime, isSolved, loopState, modeLabel, parseJsonString, planRecord,
} from "/js/metrics.js";
import { PALETTE, lineChart, sparkline } from "/js/charts.js";
import { drawScene } from "/js/sceneview.js";

const MAX_PLANS = 25;
const MAX_RATES = 60;
const $ = (id) => document.getElementById(id);

const ros = new Ros();
const state = { plans: [], tpix: new Map(), rates: [], scene: null, joints: null, jointsAt: 0 };
const token = pageToken();

// --- connection --------------------------------------------------------------------------------------

ros.addEventListener("state", (ev) => {
  const { state: s } = ev.detail;
  $("conn").className = `pill ${s}`;
  $("conn").textContent = { open: "Connected", connecting: "Connecting…", closed: "Not connected" }[s];
  if (s === "open") loadCampaigns();
});

// --- plans -------------------------------------------------------------------------------------------

function cell(text, className = "") {
  const td = document.createElement("td");
  td.textContent = text;
  if (className) td.className = className;
  return td;
}

function renderPlans() {
  const body = $("plans-body");
  if (!state.plans.length) return;
  body.replaceChildren(
    ...state.plans.map((p) => {
      const tr = document.createElement("tr");
      if (p.status && !isSolved(p.status)) tr.className = "failed";
      tr.append(
        cell(p.iteration ?? "–", "num"),
        cell(p.mode ?? "–"),
        cell(p.planner ?? "–"),
        cell(p.status ? p.status.toLowerCase().replace(/_/g, " ") : "–"),
        cell(fmtTime(p.planning_time_s), "r"),
        cell(fmtNumber(p.length, 3), "r"),
        cell(fmtMetres(p.tcp_length_m), "r"),
        cell(fmtNumber(p.smoothness, 3), "r"),
        cell(fmtMetres(p.clearance_mean_m), "r"),
        cell(fmtMetres(p.clearance_min_m), "r"),
        cell(fmtMetres(p.min_separation_m), "r"),
        cell(fmtNumber(p.tpix, 2), "r"),
      );
      const reason = p.reason ? ` (${p.reason})` : "";
      tr.title = `${p.planner ?? "plan"} ${p.status ?? ""}${reason}`;
      return tr;
    }),
  );
  $("plans-count").textContent = `last ${state.plans.length} (newest first)`;
}

function renderTpix() {
  const series = [...state.tpix.entries()].map(([name, points], i) => ({
    name, points, color: PALETTE[i % PALETTE.length],
  }));
  lineChart($("tpix-chart"), series, {
    yMin: 0, yMax: 1, xLabel: "iteration", emptyText: "TPIx appears once the loop reports it.",
  });
}

ros.subscribe("/hrieval/plan_metrics", "std_msgs/String", (msg) => {
  const plan = planRecord(msg);
  state.plans.unshift(plan);
  state.plans.length = Math.min(state.plans.length, MAX_PLANS);
  if (typeof plan.tpix === "number" && typeof plan.iteration === "number") {
    const name = plan.planner ?? "planner";
    const points = state.tpix.get(name) ?? [];
    const same = points.findIndex((p) => p[0] === plan.iteration);
    if (same >= 0) points[same] = [plan.iteration, plan.tpix];
    else points.push([plan.iteration, plan.tpix]);
    state.tpix.set(name, points.slice(-500));
  }
  renderPlans();
  renderTpix();
});

// --- loop state and scene rate -----------------------------------------------------------------------

ros.subscribe("/hrieval/loop_state", "std_msgs/String", (msg) => {
  const l = loopState(msg);
  $("s-mode").textContent = modeLabel(l.mode);
  $("s-iteration").textContent = l.iteration ?? "–";
  $("s-planner").textContent = l.planner ?? "–";
  $("s-experiment").textContent = l.experiment ?? "–";
  $("s-status").textContent = l.status ?? "–";
});

ros.subscribe("/hrieval/scene_rate", "std_msgs/Float32", (msg) => {
  const hz = Number(msg?.data);
  if (!Number.isFinite(hz)) return;
  state.rates.push(hz);
  if (state.rates.length > MAX_RATES) state.rates.shift();
  $("s-rate").textContent = `${hz.toFixed(2)} Hz`;
  sparkline($("rate-chart"), state.rates, { unit: "Hz", label: "scene rate" });
}, { throttle_rate: 200, queue_length: 1 });

// --- scene and joints --------------------------------------------------------------------------------

function renderScene() {
  if (!state.scene) return;
  const s = drawScene($("scene"), state.scene);
  $("scene-info").textContent =
    `${s.occupied.length} occupied cells · ${s.capsules.length} body parts · ${s.robot.length} robot points`;
}

ros.subscribe("/hrieval/scene", "std_msgs/String", (msg) => {
  state.scene = parseJsonString(msg);
  renderScene();
}, { throttle_rate: 100, queue_length: 1 });

ros.subscribe("/joint_states", "sensor_msgs/JointState", (msg) => {
  state.joints = msg;
  state.jointsAt = Date.now();
  renderJoints();
}, { throttle_rate: 100, queue_length: 1 });

function renderJoints() {
  const msg = state.joints;
  if (!msg || !Array.isArray(msg.position)) return;
  const names = Array.isArray(msg.name) ? msg.name : [];
  $("joints-body").replaceChildren(
    ...msg.position.map((q, i) => {
      const tr = document.createElement("tr");
      const deg = (q * 180) / Math.PI;
      tr.append(cell(names[i] ?? `joint ${i + 1}`), cell(`${deg.toFixed(1)}°`, "r"));
      const td = document.createElement("td");
      const bar = document.createElement("div");
      bar.className = "bar";
      const fill = document.createElement("span");
      const frac = Math.max(-1, Math.min(1, deg / 360)) / 2; // ±360° over the half widths
      fill.style.left = `${50 + Math.min(0, frac) * 100}%`;
      fill.style.width = `${Math.abs(frac) * 100}%`;
      bar.append(fill);
      td.append(bar);
      tr.append(td);
      return tr;
    }),
  );
}

setInterval(() => {
  if (state.jointsAt) $("joints-age").textContent = `${((Date.now() - state.jointsAt) / 1000).toFixed(0)} s ago`;
}, 1000);
window.addEventListener("resize", renderScene);

// --- stored campaigns --------------------------------------------------------------------------------

function link(href, text) {
  const a = document.createElement("a");
  a.href = href;
  a.textContent = text;
  return a;
}

async function loadCampaigns() {
  const box = $("campaigns");
  let listing;
  try {
    // the first listing of a database may rank its planners (hrieval recommend): seconds on a busy machine
    const values = await ros.callService("/hrieval/campaigns", {}, { timeoutMs: 30000 });
    if (values.success === false) throw new Error(values.message || "the service failed");
    listing = JSON.parse(values.message || "{}");
  } catch (err) {
    const p = document.createElement("p");
    p.className = "muted";
    p.textContent = `Stored campaigns are not available: ${err.message}`;
    box.replaceChildren(p);
    return;
  }
  renderAppSessions(Array.isArray(listing.app_sessions) ? listing.app_sessions : []);
  const campaigns = Array.isArray(listing.campaigns) ? listing.campaigns : [];
  if (!campaigns.length) {
    const p = document.createElement("p");
    p.className = "muted";
    p.textContent = "No stored campaign yet. Run a campaign and build its report to see it here.";
    box.replaceChildren(p);
    return;
  }
  const ul = document.createElement("ul");
  ul.className = "campaign-list";
  for (const c of campaigns) {
    const li = document.createElement("li");
    li.className = "campaign";
    const h = document.createElement("h3");
    h.textContent = c.title || c.name;
    const meta = document.createElement("p");
    meta.className = "meta";
    const bits = [];
    if (c.name && c.title && c.title !== c.name) bits.push(c.name);
    if (typeof c.runs === "number") bits.push(`${c.runs} runs`);
    if (Array.isArray(c.planners) && c.planners.length) bits.push(c.planners.join(", "));
    if (c.updated) bits.push(new Date(c.updated).toLocaleString());
    meta.textContent = bits.join(" · ") || "stored campaign";
    const links = document.createElement("div");
    links.className = "links";
    if (c.report_url) links.append(link(c.report_url, "Open the report"));
    for (const t of (c.tables || []).slice(0, 6)) links.append(link(t.url, t.title || "table"));
    li.append(h, meta, links);
    if (c.recommendation) li.append(renderRecommendation(c.recommendation));
    const figures = (c.figures || []).slice(0, 6);
    if (figures.length) {
      const figs = document.createElement("div");
      figs.className = "figs";
      for (const f of figures) {
        const a = link(f.url, "");
        const img = document.createElement("img");
        img.src = f.url;
        img.alt = f.title || "figure";
        img.loading = "lazy";
        a.append(img);
        figs.append(a);
      }
      li.append(figs);
    }
    ul.append(li);
  }
  box.replaceChildren(ul);
}

// The planner recommendation of a static campaign (hrieval recommend, computed by the server's
// recommender): per experiment the ranked configs with their bootstrap "first" share and the advice.
// Whole percent, ties to even like Python's format: the advice sentence (written by hrieval) says the same.
function pct(x) {
  if (typeof x !== "number") return "–";
  const v = 100 * x;
  let r = Math.round(v);
  if (Math.abs(v - Math.trunc(v)) === 0.5 && r % 2 !== 0) r -= 1;
  return `${r} %`;
}

function renderRecommendation(rec) {
  const box = document.createElement("div");
  box.className = "recommendation";
  const head = document.createElement("h4");
  const objective = rec.objective === "tpix" ? "TPIx" : rec.objective;
  head.textContent = `Recommendation · ${objective}`;
  head.title = `${rec.resamples} bootstrap resamples, seed ${rec.seed}; Holm-adjusted pairs at alpha = ${rec.alpha}`
    + " (hrieval recommend)";
  box.append(head);
  for (const scene of Array.isArray(rec.scenes) ? rec.scenes : []) {
    const div = document.createElement("div");
    div.className = "rec-scene";
    div.dataset.experiment = scene.experiment;
    const ranked = (scene.ranking || []).filter((t) => !t.excluded);
    const best = ranked[0];
    const line = document.createElement("p");
    line.className = "rec-best";
    const exp = document.createElement("span");
    exp.className = "rec-exp";
    exp.textContent = scene.experiment;
    line.append(exp, " ");
    if (best) {
      const b = document.createElement("b");
      b.textContent = best.config;
      line.append(b, ` first in ${pct(best.first)} of resamples`);
      const others = ranked.slice(1, 4).map((t) => `${t.rank}. ${t.config} ${pct(t.first)}`);
      if (others.length) {
        const rest = document.createElement("span");
        rest.className = "muted";
        rest.textContent = ` · ${others.join(" · ")}`;
        line.append(rest);
      }
    } else {
      line.append("no config ranked");
    }
    const advice = document.createElement("p");
    advice.className = "rec-advice";
    advice.textContent = scene.advice || "";
    div.append(line, advice);
    box.append(div);
  }
  return box;
}

// The person's side: app sessions and repetitions stored beside the plans (hrieval.store.app).
function renderAppSessions(sessions) {
  const box = $("app-sessions");
  if (!box) return;
  if (!sessions.length) {
    const p = document.createElement("p");
    p.className = "muted";
    p.textContent = "No app session stored.";
    box.replaceChildren(p);
    return;
  }
  const table = document.createElement("table");
  const head = table.createTHead().insertRow();
  for (const h of ["participant", "session", "started", "ended", "repetitions"]) {
    const th = document.createElement("th");
    th.textContent = h;
    head.append(th);
  }
  const body = table.createTBody();
  for (const s of sessions) {
    const row = body.insertRow();
    const counts = Object.entries(s.counts || {}).map(([k, v]) => `${k} ${v}`).join(", ");
    const when = (t) => (typeof t === "number" ? new Date(t * 1000).toLocaleString() : "running");
    for (const text of [s.participant, s.session_key, when(s.started_at), when(s.ended_at),
      `${s.repetitions}${counts ? ` (${counts})` : ""}`]) {
      row.insertCell().textContent = String(text);
    }
  }
  box.replaceChildren(table);
}

$("campaigns-refresh").addEventListener("click", loadCampaigns);

// --- start -------------------------------------------------------------------------------------------

$("app-link").href = token ? `/app/?token=${encodeURIComponent(token)}` : "/app/";
renderTpix();
sparkline($("rate-chart"), [], { label: "scene rate" });
ros.connect(websocketUrl(location.host, token));
