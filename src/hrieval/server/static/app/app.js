// The phone app (paper §3.2): connect to the server, choose an exercise, touch the green circle.
// Talks rosbridge v2 to the hrieval server; topics in docs/topics.md.

import { Ros, pageToken, websocketUrl } from "/js/rosbridge.js";
import {
  fmtMetres, fmtNumber, fmtTime, isSolved, loopState, modeLabel, planRecord,
} from "/js/metrics.js";
import { EXERCISES, attachGesture, exerciseById } from "/app/exercises.js";
import { Progress } from "/app/progress.js";

const TOPIC_CIRCLE = "/huro_app_circle";
const TOPIC_TRACKING = "/hu_app_user_tracking";
const TOPIC_APP_SESSION = "/hrieval/app_session";
const TOPIC_METRICS = "/hrieval/plan_metrics";
const TOPIC_LOOP = "/hrieval/loop_state";
const KEY_SERVER = "hrieval.app.server";
const KEY_TOKEN = "hrieval.app.token";
const KEY_PARTICIPANT = "hrieval.app.participant";

const $ = (id) => document.getElementById(id);
const ros = new Ros();
const progress = new Progress();
const server = { plans: 0, lastPlan: null, loop: null };
let detachGesture = null;
let tracking = false;
let current = null; // the exercise on screen
let told = ""; // the participant and exercise last sent on /hrieval/app_session

// The page may be opened as /app; the service worker's scope (and the installed app) is /app/.
if (location.pathname === "/app") history.replaceState(null, "", `/app/${location.search}${location.hash}`);

const storage = {
  get: (key) => { try { return localStorage.getItem(key) || ""; } catch { return ""; } },
  set: (key, value) => { try { localStorage.setItem(key, value); } catch { /* private mode */ } },
};

const token = pageToken() || storage.get(KEY_TOKEN);
if (pageToken()) storage.set(KEY_TOKEN, pageToken());

// --- screens -----------------------------------------------------------------------------------------

function show(screen) {
  for (const el of document.querySelectorAll(".screen")) el.hidden = el.id !== `screen-${screen}`;
  const heading = document.querySelector(`#screen-${screen} h1`);
  heading?.setAttribute("tabindex", "-1");
  heading?.focus({ preventScroll: true });
  window.scrollTo(0, 0);
}

function route() {
  const [name, arg] = location.hash.replace(/^#\/?/, "").split("/");
  leaveExercise();
  if (!ros.connected && ros.state !== "connecting" && name !== "connect") {
    if (storage.get(KEY_SERVER) && name) connect(storage.get(KEY_SERVER));
    else return show("connect");
  }
  if (name === "exercise" && exerciseById(arg)) return enterExercise(exerciseById(arg));
  if (name === "exercises") return (renderList(), show("exercises"));
  return show("connect");
}

// --- connect -----------------------------------------------------------------------------------------

function connect(address) {
  let url;
  try {
    url = websocketUrl(address, token);
  } catch {
    setConnectStatus(`“${address}” is not an address like 192.168.1.20:9090.`, true);
    return false;
  }
  storage.set(KEY_SERVER, address);
  ros.connect(url);
  return true;
}

function setConnectStatus(text, error = false) {
  $("connect-status").textContent = text;
  $("connect-status").classList.toggle("error", error);
}

ros.addEventListener("state", (ev) => {
  const { state, error } = ev.detail;
  const pill = $("conn");
  pill.className = `pill ${state}`;
  pill.textContent = { open: "Connected", connecting: "Connecting…", closed: "Not connected" }[state];
  if (state === "open") {
    told = ""; // a new connection (perhaps a restarted server): say it again
    setConnectStatus("Connected.");
    if (!location.hash || location.hash === "#connect") location.hash = "#exercises";
  } else if (state === "closed" && error) {
    setConnectStatus(`Cannot reach the server (${error}). Retrying…`, true);
  }
});

$("connect-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const address = $("server").value.trim() || location.host;
  if (connect(address)) setConnectStatus("Connecting…");
});

$("disconnect").addEventListener("click", () => {
  ros.close();
  location.hash = "#connect";
});

// --- exercise list -----------------------------------------------------------------------------------

function renderList() {
  const list = $("exercise-list");
  list.replaceChildren(
    ...EXERCISES.map((ex) => {
      const s = progress.summary(ex.id);
      const li = document.createElement("li");
      const button = document.createElement("button");
      button.type = "button";
      button.className = "exercise";
      button.dataset.exercise = ex.id;
      button.innerHTML = `<span class="icon" aria-hidden="true"></span><span class="name"></span>
        <span class="desc"></span><span class="count"></span>`;
      button.querySelector(".icon").textContent = ex.icon;
      button.querySelector(".name").textContent = ex.title;
      button.querySelector(".desc").textContent = ex.summary;
      button.querySelector(".count").textContent = s.total
        ? `${s.total} repetition${s.total === 1 ? "" : "s"} in ${s.sessions} session${s.sessions === 1 ? "" : "s"} · ${s.today} today`
        : "Not done yet";
      button.addEventListener("click", () => { location.hash = `#exercise/${ex.id}`; });
      li.append(button);
      return li;
    }),
  );
  renderLoop();
}

// --- the exercise ------------------------------------------------------------------------------------

function enterExercise(ex) {
  current = ex;
  progress.start(ex.id);
  $("exercise-title").textContent = ex.title;
  $("exercise-how").textContent = ex.how;
  $("reps").textContent = "0";
  $("reps-unit").textContent = "repetitions";
  $("feedback").textContent = "";
  detachGesture = attachGesture($("target"), $("target-label"), ex, { onRep: repetitionDone, onFeedback: feedback });
  renderPlan();
  renderProgress();
  show("exercise");
}

function leaveExercise() {
  detachGesture?.();
  detachGesture = null;
  if (current) progress.finish();
  current = null;
}

function feedback(text) {
  $("feedback").textContent = text;
}

// The study's app sessions on the server (docs/topics.md, "App sessions"): this phone's anonymous id (random,
// kept on the phone) and the exercise on screen, sent before the repetition or tracking change they describe.
function participantId() {
  let id = storage.get(KEY_PARTICIPANT);
  if (!/^[A-Za-z0-9_.-]{1,64}$/.test(id)) {
    const bytes = crypto.getRandomValues(new Uint8Array(4));
    id = `phone-${Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("")}`;
    storage.set(KEY_PARTICIPANT, id);
  }
  return id;
}

function tellSession() {
  if (!current) return;
  const data = JSON.stringify({ participant: participantId(), exercise: current.id });
  if (data !== told && ros.publish(TOPIC_APP_SESSION, "std_msgs/String", { data })) told = data;
}

function repetitionDone() {
  const reps = progress.addRep();
  $("reps").textContent = String(reps);
  $("reps-unit").textContent = reps === 1 ? "repetition" : "repetitions";
  tellSession();
  const sent = ros.publish(TOPIC_CIRCLE, "std_msgs/Bool", { data: true });
  feedback(sent ? `Well done! Repetition ${reps}. The robot is moving…` : "Well done! (Not connected: the robot was not told.)");
  renderProgress();
}

$("tracking").addEventListener("click", () => {
  tellSession();
  if (!ros.publish(TOPIC_TRACKING, "std_msgs/Bool", { data: !tracking })) {
    feedback("Not connected: the robot was not told. Try again in a moment.");
    return;
  }
  tracking = !tracking;
  $("tracking").setAttribute("aria-pressed", String(tracking));
  $("tracking").textContent = tracking ? "Stop tracking" : "Start tracking";
  feedback(tracking ? "The robot follows you now." : "Tracking stopped.");
});

function renderProgress() {
  if (!current) return;
  const s = progress.summary(current.id);
  const n = server.plans;
  const plans = n ? ` The robot reported ${n} move${n === 1 ? "" : "s"} since you connected.` : "";
  $("progress-summary").textContent =
    `Today ${s.today} · all time ${s.total} in ${s.sessions} session${s.sessions === 1 ? "" : "s"} · best ${s.best}.${plans}`;
  $("progress-sessions").replaceChildren(
    ...progress.recent(current.id, 4).map((session) => {
      const li = document.createElement("li");
      const when = new Date(session.start).toLocaleString([], { dateStyle: "medium", timeStyle: "short" });
      li.textContent = `${when}: ${session.reps} repetition${session.reps === 1 ? "" : "s"}`;
      return li;
    }),
  );
}

// --- what the server reports -------------------------------------------------------------------------

function renderPlan() {
  const p = server.lastPlan;
  if (!p) return;
  $("m-iteration").textContent = p.iteration === undefined ? "–" : `#${p.iteration}`;
  $("m-planner").textContent = p.planner ?? "–";
  $("m-status").textContent = p.status ? (isSolved(p.status) ? "Solved" : p.status.toLowerCase().replace(/_/g, " ")) : "–";
  $("m-status").className = p.status ? (isSolved(p.status) ? "status-ok" : "status-bad") : "";
  $("m-time").textContent = fmtTime(p.planning_time_s);
  $("m-length").textContent = p.tcp_length_m !== undefined ? fmtMetres(p.tcp_length_m) : fmtNumber(p.length, 2, "rad");
  $("m-clearance").textContent = fmtMetres(p.clearance_min_m);
  $("m-separation").textContent = fmtMetres(p.min_separation_m);
  $("m-smoothness").textContent = fmtNumber(p.smoothness, 3);
}

function loopText() {
  const l = server.loop;
  if (!l) return "Waiting for the robot…";
  const parts = [modeLabel(l.mode)];
  if (l.iteration !== undefined) parts.push(`iteration ${l.iteration}`);
  if (l.planner) parts.push(l.planner);
  if (l.experiment) parts.push(l.experiment);
  if (l.status) parts.push(l.status);
  return parts.join(" · ");
}

function renderLoop() {
  $("loop-line").textContent = loopText();
  $("list-loop").textContent = loopText();
}

ros.subscribe(TOPIC_METRICS, "std_msgs/String", (msg) => {
  server.lastPlan = planRecord(msg);
  server.plans += 1;
  renderPlan();
  renderProgress();
  if (current) {
    const card = document.querySelector(".robot");
    card.classList.remove("fresh");
    void card.offsetWidth;
    card.classList.add("fresh");
    if (/moving/.test($("feedback").textContent)) feedback("The robot has moved. Touch the circle again.");
  }
});

ros.subscribe(TOPIC_LOOP, "std_msgs/String", (msg) => {
  server.loop = loopState(msg);
  renderLoop();
});

// --- start -------------------------------------------------------------------------------------------

$("server").value = storage.get(KEY_SERVER) || location.host;
$("token-hint").hidden = !token;
$("dashboard-link").href = token ? `/?token=${encodeURIComponent(token)}` : "/";
window.addEventListener("hashchange", route);
route();

if ("serviceWorker" in navigator && window.isSecureContext) {
  navigator.serviceWorker.register("/app/sw.js", { scope: "/app/" }).catch((err) => {
    console.info("offline support unavailable:", err.message);
  });
}
