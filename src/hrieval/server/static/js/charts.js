// Small SVG charts without libraries: a line chart with axes and a legend, and a sparkline.

const SVG = "http://www.w3.org/2000/svg";
export const PALETTE = ["#0a6a66", "#c0512b", "#3f5fb0", "#8a6d00", "#8e3e8e", "#2d7f2d", "#5b6770"];

function el(name, attrs = {}, text = "") {
  const node = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
  if (text) node.textContent = text;
  return node;
}

function niceTicks(lo, hi, count = 5) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / count;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 2.5, 5, 10].map((m) => m * mag).find((s) => s >= raw) || raw;
  const ticks = [];
  for (let t = Math.ceil(lo / step) * step; t <= hi + step * 1e-9; t += step) ticks.push(Number(t.toFixed(10)));
  return ticks;
}

/**
 * Draw series [{name, points: [[x, y], ...]}] into `svg` (its viewBox gives the size).
 * Options: yMin/yMax (fixed range), xLabel, emptyText.
 */
export function lineChart(svg, series, { yMin, yMax, xLabel = "", emptyText = "No data yet." } = {}) {
  const [, , W, H] = svg.getAttribute("viewBox").split(/\s+/).map(Number);
  const pad = { l: 40, r: 12, t: 26, b: 32 };
  svg.replaceChildren();
  const all = series.flatMap((s) => s.points);
  if (!all.length) {
    svg.append(el("text", { x: W / 2, y: H / 2, "text-anchor": "middle" }, emptyText));
    return;
  }
  let x0 = Math.min(...all.map((p) => p[0]));
  let x1 = Math.max(...all.map((p) => p[0]));
  if (x1 === x0) { x0 -= 1; x1 += 1; }
  const y0 = yMin ?? Math.min(...all.map((p) => p[1]));
  const y1 = yMax ?? Math.max(...all.map((p) => p[1]));
  const sx = (x) => pad.l + ((x - x0) / (x1 - x0)) * (W - pad.l - pad.r);
  const sy = (y) => H - pad.b - ((y - y0) / (y1 - y0 || 1)) * (H - pad.t - pad.b);

  for (const t of niceTicks(y0, y1, 4)) {
    svg.append(el("line", { class: "gridline", x1: pad.l, x2: W - pad.r, y1: sy(t), y2: sy(t) }));
    svg.append(el("text", { x: pad.l - 6, y: sy(t) + 4, "text-anchor": "end" }, String(t)));
  }
  const xticks = niceTicks(x0, x1, 6).filter((t) => Number.isInteger(t));
  for (const t of xticks) svg.append(el("text", { x: sx(t), y: H - pad.b + 15, "text-anchor": "middle" }, String(t)));
  svg.append(el("line", { class: "axis", x1: pad.l, x2: W - pad.r, y1: H - pad.b, y2: H - pad.b }));
  svg.append(el("line", { class: "axis", x1: pad.l, x2: pad.l, y1: pad.t, y2: H - pad.b }));
  if (xLabel) svg.append(el("text", { x: W - pad.r, y: H - 4, "text-anchor": "end" }, xLabel));

  let lx = pad.l;
  series.forEach((s, i) => {
    const color = s.color || PALETTE[i % PALETTE.length];
    const pts = [...s.points].sort((a, b) => a[0] - b[0]);
    if (pts.length > 1) {
      const d = pts.map((p, k) => `${k ? "L" : "M"}${sx(p[0]).toFixed(1)},${sy(p[1]).toFixed(1)}`).join("");
      svg.append(el("path", { class: "series", d, stroke: color }));
    }
    for (const p of pts.slice(-60)) {
      const dot = el("circle", { cx: sx(p[0]), cy: sy(p[1]), r: 3.2, fill: color });
      dot.append(el("title", {}, `${s.name}: iteration ${p[0]}, ${p[1].toFixed(3)}`));
      svg.append(dot);
    }
    svg.append(el("rect", { x: lx, y: 8, width: 10, height: 10, rx: 2, fill: color }));
    const label = el("text", { class: "legend-text", x: lx + 14, y: 17 }, s.name);
    svg.append(label);
    lx += 24 + 7 * s.name.length;
  });
}

/** A filled sparkline of `values` (newest last), with the last value printed at the right. */
export function sparkline(svg, values, { unit = "", label = "" } = {}) {
  const [, , W, H] = svg.getAttribute("viewBox").split(/\s+/).map(Number);
  svg.replaceChildren();
  const pad = { l: 4, r: 70, t: 8, b: 8 };
  if (!values.length) {
    svg.append(el("text", { x: 4, y: H / 2 + 4 }, `${label}: no data yet`));
    return;
  }
  const hi = Math.max(...values, 1e-9);
  const sx = (i) => pad.l + (values.length === 1 ? 1 : i / (values.length - 1)) * (W - pad.l - pad.r);
  const sy = (v) => H - pad.b - (v / hi) * (H - pad.t - pad.b);
  const line = values.map((v, i) => `${i ? "L" : "M"}${sx(i).toFixed(1)},${sy(v).toFixed(1)}`).join("");
  svg.append(el("path", { class: "area", d: `${line}L${sx(values.length - 1)},${H - pad.b}L${sx(0)},${H - pad.b}Z` }));
  svg.append(el("path", { class: "series", d: line }));
  svg.append(el("line", { class: "axis", x1: pad.l, x2: W - pad.r, y1: H - pad.b, y2: H - pad.b }));
  const last = values[values.length - 1];
  svg.append(el("text", { x: W - pad.r + 6, y: H / 2 - 2 }, label));
  svg.append(el("text", { x: W - pad.r + 6, y: H / 2 + 13 }, `${last.toFixed(2)} ${unit}`.trim()));
}
