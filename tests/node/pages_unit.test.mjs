// Unit tests of the pages' shared modules (no browser): node --test tests/node/pages_unit.test.mjs
import assert from "node:assert/strict";
import { test } from "node:test";

globalThis.location = { host: "127.0.0.1:9090", protocol: "http:", search: "?token=abc" };
const metrics = await import("../../src/hrieval/server/static/js/metrics.js");
const { websocketUrl, pageToken } = await import("../../src/hrieval/server/static/js/rosbridge.js");

const msg = (obj) => ({ data: JSON.stringify(obj) });

test("plan record: canonical fields", () => {
  const p = metrics.planRecord(msg({
    iteration: 5, mode: "reaching", planner: "RRTConnect", status: "EXACT", planning_time_s: 0.021,
    length: 1.2, tcp_length_m: 0.31, smoothness: 0.04, clearance_mean_m: 0.14, clearance_min_m: 0.08,
    min_separation_m: 0.23, tpix: 0.91,
  }));
  assert.equal(p.iteration, 5);
  assert.equal(p.mode, "reaching");
  assert.equal(p.planning_time_s, 0.021);
  assert.equal(p.clearance_min_m, 0.08);
  assert.equal(p.tpix, 0.91);
});

test("plan record: the live loop's record names", () => {
  const p = metrics.planRecord(msg({
    sequence: 3, mode: 1, status: 4, times_s: { ppt: 0.01, it: 0, st: 0.002, pt: 0.001, T: 0.013 },
    metrics: { length: 1.1, clearance: 0.1, clearance_min: 0.05 }, safety: { figures: { min_separation_m: 0.2 } },
  }));
  assert.equal(p.iteration, 3);
  assert.equal(p.mode, "tracking");
  assert.equal(p.status, "TIMEOUT");
  assert.equal(p.planning_time_s, 0.013);
  assert.equal(p.clearance_mean_m, 0.1);
  assert.equal(p.min_separation_m, 0.2);
});

test("bad messages give empty records, never exceptions", () => {
  for (const bad of [undefined, {}, { data: "not json" }, { data: "[1, 2]" }, { data: "null" }, { data: 7 }]) {
    const p = metrics.planRecord(bad);
    assert.equal(p.planner, undefined);
    assert.deepEqual(metrics.loopState(bad).raw, {});
  }
});

test("formatting", () => {
  assert.equal(metrics.fmtTime(0.021), "21 ms");
  assert.equal(metrics.fmtTime(0.0042), "4.2 ms");
  assert.equal(metrics.fmtTime(10.04), "10.04 s");
  assert.equal(metrics.fmtTime(undefined), "–");
  assert.equal(metrics.fmtMetres(0.084), "8.4 cm");
  assert.equal(metrics.fmtMetres(1.5), "1.50 m");
  assert.equal(metrics.fmtNumber(NaN), "–");
  assert.equal(metrics.modeLabel("reaching"), "Mode 2 · reaching");
});

test("websocket url from what a person types", () => {
  assert.equal(websocketUrl("192.168.1.20:9090"), "ws://192.168.1.20:9090/");
  assert.equal(websocketUrl(" http://robot.local:9090/app "), "ws://robot.local:9090/");
  assert.equal(websocketUrl("wss://robot.local"), "wss://robot.local/");
  assert.equal(websocketUrl("", "t k"), "ws://127.0.0.1:9090/?token=t+k");
  assert.equal(pageToken(), "abc");
  assert.throws(() => websocketUrl("not a host:port:x"));
});
