// Drive the phone app and the dashboard in Debian's chromium (playwright-core, no downloaded browser).
//
//   node tests/node/app_browser.mjs http://127.0.0.1:9090 <screenshot dir>
//
// Used by tests/test_app_browser.py, which runs the server with the real live loop behind it
// (attach_to_bridge: E1, a simulated person). Steps: open the dashboard (desktop size); open /app on a
// phone-sized touch screen, connect, open "Touch the circle", start tracking; wait until the loop is in
// mode 2 (the simulated person reached the phone the robot brought), tap the circle, wait for the robot's
// move (its plan's metrics); check the service worker and the stored progress; back on the dashboard, wait
// for that plan; last, do "Touch and hold" and "Swipe" with a mouse.
// Prints one JSON object with what the pages showed and every console error; exits 1 (with the error on
// stderr) when a step fails.

import { mkdirSync } from "node:fs";
import { join } from "node:path";
import { chromium } from "playwright-core";

const [base, outDir] = process.argv.slice(2);
if (!base || !outDir) {
  console.error("usage: node app_browser.mjs <base url> <screenshot dir>");
  process.exit(2);
}
mkdirSync(outDir, { recursive: true });
const executablePath = process.env.HRIEVAL_CHROMIUM || "/usr/bin/chromium";
const STEP_MS = 15000;
const MODE2_MS = 40000; // tracking start -> the person's first reach (about 5 s of the script) -> mode 2
const problems = [];
const log = [];
const result = { app: {}, dashboard: {}, problems, log };

function watch(page, name) {
  page.on("console", (msg) => {
    if (msg.type() === "error") problems.push(`${name} console error: ${msg.text()}`);
    else log.push(`${name} ${msg.type()}: ${msg.text()}`);
  });
  page.on("pageerror", (err) => problems.push(`${name} page error: ${err.message}`));
  page.on("requestfailed", (req) => {
    if (!req.url().startsWith("ws")) problems.push(`${name} request failed: ${req.url()} ${req.failure()?.errorText}`);
  });
  page.on("response", (res) => {
    if (res.status() >= 400) problems.push(`${name} HTTP ${res.status()}: ${res.url()}`);
  });
}

const text = (page, selector) => page.locator(selector).innerText();
const t0 = Date.now();
result.timing = {};
const mark = (name) => { result.timing[name] = Date.now() - t0; };

const browser = await chromium.launch({
  executablePath,
  headless: true,
  args: [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync",
  ],
});
try {
  // --- dashboard, opened first so it sees the whole history -----------------------------------------
  const desk = await browser.newContext({ viewport: { width: 1280, height: 900 }, deviceScaleFactor: 1 });
  const dash = await desk.newPage();
  dash.setDefaultTimeout(STEP_MS);
  watch(dash, "dashboard");
  await dash.goto(`${base}/`);
  await dash.locator("#conn.open").waitFor();
  await dash.waitForFunction(() => /waiting for the app/.test(document.querySelector("#s-status").textContent));
  result.dashboard.status_before = await text(dash, "#s-status");
  result.dashboard.history_rows = await dash.locator("#plans-body tr:not(.empty)").count();

  mark("dashboard");
  // --- phone app -----------------------------------------------------------------------------------
  const phone = await browser.newContext({
    viewport: { width: 412, height: 915 },
    deviceScaleFactor: 2.6,
    isMobile: true,
    hasTouch: true,
  });
  const app = await phone.newPage();
  app.setDefaultTimeout(STEP_MS);
  watch(app, "app");
  await app.goto(`${base}/app`);
  await app.locator("#screen-connect").waitFor();
  result.app.path_after_load = new URL(app.url()).pathname;
  result.app.default_server = await app.locator("#server").inputValue();
  await app.screenshot({ path: join(outDir, "app-connect.png") });
  await app.locator("#connect-btn").tap();
  await app.locator("#screen-exercises").waitFor();
  result.app.exercises = await app.locator(".exercise .name").allInnerTexts();
  result.app.connection = await text(app, "#conn");
  await app.screenshot({ path: join(outDir, "app-list.png") });

  await app.locator('.exercise[data-exercise="touch"]').tap();
  await app.locator("#screen-exercise").waitFor();
  result.app.title = await text(app, "#exercise-title");
  const box = await app.locator("#target").boundingBox();
  result.app.target_css_px = Math.round(box.width);
  mark("exercise");
  await app.locator("#tracking").tap();
  result.app.tracking_pressed = await app.locator("#tracking").getAttribute("aria-pressed");
  // The loop tracks the person (mode 1) until the person reaches the phone; then each touch of the circle
  // is one exercise done, and the robot moves the phone to the next target (mode 2).
  await app.waitForFunction(() => /Mode 2/.test(document.querySelector("#loop-line").textContent), null,
    { timeout: MODE2_MS });
  mark("mode2");
  result.app.loop_before_tap = await text(app, "#loop-line");
  result.app.plan_before_tap = await text(app, "#m-iteration");
  const before = result.app.plan_before_tap;
  await app.locator("#target").tap();
  await app.waitForFunction((old) => document.querySelector("#m-iteration").textContent !== old, before);
  await app.waitForFunction(() => /moved/.test(document.querySelector("#feedback").textContent));
  for (const id of ["reps", "m-iteration", "m-planner", "m-status", "m-time", "m-length", "m-clearance",
    "m-separation", "m-smoothness", "loop-line", "feedback", "progress-summary"]) {
    result.app[id] = await text(app, `#${id}`);
  }
  mark("moved");
  await app.waitForTimeout(1300); // let the "fresh" highlight fade before the picture
  await app.screenshot({ path: join(outDir, "app.png"), fullPage: true });

  // installable: the service worker is active and has cached the shell; the manifest and icons load
  result.app.service_worker = await app.evaluate(async () => {
    // (not navigator.serviceWorker.ready: this document was created as /app, outside the scope /app/)
    let reg = null;
    for (let i = 0; i < 100 && !reg?.active; i++) {
      reg = await navigator.serviceWorker.getRegistration("/app/");
      if (!reg?.active) await new Promise((resolve) => setTimeout(resolve, 100));
    }
    if (!reg || !reg.active) return { active: false };
    const cache = await caches.open("hrieval-app-v1");
    const manifest = await (await fetch("/app/manifest.webmanifest")).json();
    const icons = await Promise.all(manifest.icons.map(async (i) => (await fetch(i.src)).status));
    return { active: true, scope: reg.scope, cached: (await cache.keys()).length, manifest: manifest.name, icons };
  });

  mark("sw");
  // progress survives a reload (localStorage), and the remembered server reconnects by itself
  await app.goto(`${base}/app/#exercises`);
  await app.locator("#screen-exercises").waitFor();
  await app.locator("#conn.open").waitFor();
  result.app.count_after_reload = await text(app, '.exercise[data-exercise="touch"] .count');

  mark("reload");
  // --- dashboard again: the new plan ---------------------------------------------------------------
  const iteration = result.app["m-iteration"].replace("#", "");
  await dash.waitForFunction(
    (it) => document.querySelector("#plans-body tr td")?.textContent === it, iteration);
  await dash.locator("#campaigns .campaign").first().waitFor();
  await dash.waitForFunction(() => !/^no scene/.test(document.querySelector("#scene-info").textContent));
  await dash.waitForFunction(() => document.querySelectorAll("#joints-body tr:not(.empty)").length > 0);
  await dash.waitForFunction(() => / Hz$/.test(document.querySelector("#s-rate").textContent));
  result.dashboard.first_row = await dash.locator("#plans-body tr").first().locator("td").allInnerTexts();
  result.dashboard.rows = await dash.locator("#plans-body tr").count();
  for (const id of ["s-mode", "s-iteration", "s-planner", "s-experiment", "s-status", "s-rate", "scene-info"]) {
    result.dashboard[id] = await text(dash, `#${id}`);
  }
  result.dashboard.campaigns = await dash.locator("#campaigns .campaign h3").allInnerTexts();
  result.dashboard.report_links = await dash.locator("#campaigns a").evaluateAll((as) => as.map((a) => a.getAttribute("href")));
  result.dashboard.tpix_series = await dash.locator("#tpix-chart path.series").count();
  result.dashboard.joints = await dash.locator("#joints-body tr").count();
  await dash.waitForTimeout(300);
  await dash.screenshot({ path: join(outDir, "dashboard.png"), fullPage: true });

  mark("dashboard2");
  // the dashboard on the phone too: no horizontal scrolling of the page
  const small = await phone.newPage();
  watch(small, "dashboard-phone");
  await small.goto(`${base}/`);
  await small.locator("#conn.open").waitFor();
  result.dashboard.phone_overflow_px = await small.evaluate(
    () => document.documentElement.scrollWidth - document.documentElement.clientWidth);
  await small.screenshot({ path: join(outDir, "dashboard-phone.png"), fullPage: true });
  // The dashboards re-render on every message of the moving robot; close them so that the exercises'
  // pointer events (one rendered frame each) are not starved of the 2 cores.
  await small.close();
  await desk.close();

  mark("phone");
  // --- the other two exercises, with a mouse (pointer events too): hold 2 s; swipe left, then right --
  const reps = async () => Number(await text(app, "#reps"));
  await app.goto(`${base}/app/#exercise/hold`);
  await app.locator("#conn.open").waitFor();
  await app.locator("#screen-exercise").waitFor();
  const hold = await app.locator("#target").boundingBox();
  const [hx, hy] = [hold.x + hold.width / 2, hold.y + hold.height / 2];
  await app.mouse.move(hx, hy);
  await app.mouse.down();
  await app.waitForTimeout(600);
  await app.mouse.up(); // too short: no repetition
  result.app.hold_short = await reps();
  result.app.hold_short_feedback = await text(app, "#feedback");
  await app.mouse.down();
  await app.waitForTimeout(2300);
  await app.mouse.up();
  result.app.hold_reps = await reps();

  mark("hold");
  await app.goto(`${base}/app/#exercise/swipe`);
  await app.locator("#screen-exercise").waitFor();
  const swipe = async (dx) => {
    const b = await app.locator("#target").boundingBox();
    const [x, y] = [b.x + b.width / 2, b.y + b.height / 2];
    await app.mouse.move(x, y);
    await app.mouse.down();
    await app.mouse.move(x + dx, y, { steps: 8 });
    await app.mouse.up();
    await app.waitForTimeout(900); // past the lock after a repetition
  };
  result.app.swipe_label = await text(app, "#target-label");
  await swipe(140); // wrong way first: the circle asks for left
  result.app.swipe_wrong = await reps();
  await swipe(-140);
  result.app.swipe_label_after = await text(app, "#target-label");
  await swipe(140);
  result.app.swipe_reps = await reps();
  mark("swipe");
} catch (err) {
  console.log(JSON.stringify(result));
  console.error(`browser step failed: ${err.stack || err}`);
  process.exitCode = 1;
} finally {
  await browser.close();
}
if (!process.exitCode) console.log(JSON.stringify(result));
