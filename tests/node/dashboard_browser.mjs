// The dashboard's "Stored campaigns" card in Debian's chromium (playwright-core, no downloaded browser).
//
//   node tests/node/dashboard_browser.mjs http://127.0.0.1:9090 <screenshot dir>
//
// Used by tests/test_dashboard_browser.py, which serves a real campaign database (with the recommender
// hrieval serve gives) and its HTML report. Opens the dashboard at desktop and phone sizes, waits for the
// campaign cards and their recommendation, presses Refresh, and prints one JSON object with what the card
// shows and every console error; exits 1 (with the error on stderr) when a step fails.

import { mkdirSync } from "node:fs";
import { join } from "node:path";
import { chromium } from "playwright-core";

const [base, outDir] = process.argv.slice(2);
if (!base || !outDir) {
  console.error("usage: node dashboard_browser.mjs <base url> <screenshot dir>");
  process.exit(2);
}
mkdirSync(outDir, { recursive: true });
const problems = [];
const result = { problems, report_requests: [] };

function watch(page, name) {
  page.on("console", (msg) => {
    // The report (a static page) has no icon: chromium's own /favicon.ico request is not the page's; every
    // request of the page itself is checked by the "response" handler.
    if (name === "report" && /Failed to load resource/.test(msg.text())) return;
    if (msg.type() === "error") problems.push(`${name} console error: ${msg.text()}`);
  });
  page.on("pageerror", (err) => problems.push(`${name} page error: ${err.message}`));
  page.on("response", (res) => {
    if (res.status() >= 400) problems.push(`${name} HTTP ${res.status()}: ${res.url()}`);
  });
}

// What one campaign card shows: title, meta line, links, and per experiment the recommendation lines.
const readCards = (page) => page.locator("#campaigns .campaign").evaluateAll((cards) => cards.map((li) => ({
  title: li.querySelector("h3")?.textContent ?? "",
  meta: li.querySelector(".meta")?.textContent ?? "",
  links: [...li.querySelectorAll(".links a")].map((a) => a.getAttribute("href")),
  figures: li.querySelectorAll(".figs img").length,
  recommendation_head: li.querySelector(".recommendation h4")?.textContent ?? null,
  scenes: [...li.querySelectorAll(".rec-scene")].map((d) => ({
    experiment: d.dataset.experiment,
    best: d.querySelector(".rec-best b")?.textContent ?? null,
    line: d.querySelector(".rec-best")?.textContent ?? "",
    advice: d.querySelector(".rec-advice")?.textContent ?? "",
  })),
})));

const browser = await chromium.launch({
  executablePath: process.env.HRIEVAL_CHROMIUM || "/usr/bin/chromium",
  headless: true,
  args: ["--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking", "--disable-sync"],
});
try {
  const desk = await browser.newContext({ viewport: { width: 1280, height: 900 }, deviceScaleFactor: 1 });
  const dash = await desk.newPage();
  dash.setDefaultTimeout(30000);
  watch(dash, "dashboard");
  await dash.goto(`${base}/`);
  await dash.locator("#conn.open").waitFor();
  await dash.locator("#campaigns .campaign .recommendation .rec-scene").first().waitFor();
  result.cards = await readCards(dash);
  await dash.locator("#campaigns .campaign .recommendation").first().scrollIntoViewIfNeeded();
  await dash.screenshot({ path: join(outDir, "dashboard-campaigns.png"), fullPage: true });
  // Refresh calls the service again (the server answers from its cache: the runs did not change)
  await dash.locator("#campaigns-refresh").click();
  await dash.waitForTimeout(500);
  await dash.locator("#campaigns .campaign .recommendation .rec-scene").first().waitFor();
  result.cards_after_refresh = await readCards(dash);
  // the report the card links to opens, and holds the same recommendation
  const href = result.cards.find((c) => c.links.some((l) => l.endsWith("index.html")))?.links[0];
  if (href) {
    const report = await desk.newPage();
    watch(report, "report");
    report.on("requestfinished", (req) => result.report_requests.push(req.url()));
    await report.goto(new URL(href, base).href);
    result.report_advice = await report.locator("p:has(> b:text-is('Advice:'))").allInnerTexts();
    await report.close();
  }
  await desk.close();

  const phone = await browser.newContext({
    viewport: { width: 412, height: 915 }, deviceScaleFactor: 2, isMobile: true, hasTouch: true,
  });
  const small = await phone.newPage();
  watch(small, "dashboard-phone");
  await small.goto(`${base}/`);
  await small.locator("#campaigns .campaign .recommendation .rec-scene").first().waitFor();
  result.phone_overflow_px = await small.evaluate(
    () => document.documentElement.scrollWidth - document.documentElement.clientWidth);
  await small.locator("#campaigns").scrollIntoViewIfNeeded();
  await small.screenshot({ path: join(outDir, "dashboard-campaigns-phone.png"), fullPage: true });
  await phone.close();
} catch (err) {
  console.error(err.stack || String(err));
  console.log(JSON.stringify(result));
  await browser.close();
  process.exit(1);
}
await browser.close();
console.log(JSON.stringify(result));
