// Top (x–y) and side (x–z) views of the scene message of /hrieval/scene (docs/topics.md), on a 2-D canvas.
// World frame, metres, z up, robot base at the origin.

const COLORS = {
  grid: "#e2e8eb", axis: "#9aa9b2", text: "#4b5b67",
  robot: "#0a6a66", joint: "#ffffff", person: "rgba(224, 137, 47, 0.55)", personEdge: "#b5641a",
  occupied: "rgba(125, 139, 150, 0.7)", table: "rgba(201, 183, 154, 0.55)", goal: "#1f9d4c",
};
const MAX_CELLS = 20000;

const isPoint = (p) => Array.isArray(p) && p.length >= 3 && p.every((v) => typeof v === "number" && Number.isFinite(v));

/** Keep only well-formed parts of a scene message, so a bad field never breaks the drawing. */
export function cleanScene(scene) {
  const s = scene && typeof scene === "object" ? scene : {};
  const capsules = (Array.isArray(s.person_capsules) ? s.person_capsules : [])
    .filter((c) => c && isPoint(c.a) && isPoint(c.b ?? c.a))
    .map((c) => ({ a: c.a, b: c.b ?? c.a, r: Number(c.r ?? c.radius) || 0.05, name: c.name || "" }));
  const table = s.table && Array.isArray(s.table.x) && Array.isArray(s.table.y) ? s.table : null;
  return {
    robot: (Array.isArray(s.robot_points) ? s.robot_points : []).filter(isPoint),
    capsules,
    occupied: (Array.isArray(s.occupied) ? s.occupied : []).filter(isPoint).slice(0, MAX_CELLS),
    voxel: Number(s.voxel_m) > 0 ? Number(s.voxel_m) : 0.05,
    table,
    goal: isPoint(s.goal) ? s.goal : null,
  };
}

function bounds(scene) {
  const pts = [[0, 0, 0], ...scene.robot, ...scene.occupied];
  for (const c of scene.capsules) {
    for (const p of [c.a, c.b]) {
      pts.push(p.map((v) => v + c.r), p.map((v) => v - c.r));
    }
  }
  if (scene.table) {
    pts.push([scene.table.x[0], scene.table.y[0], scene.table.z_top ?? 0]);
    pts.push([scene.table.x[1], scene.table.y[1], scene.table.z_top ?? 0]);
  }
  if (scene.goal) pts.push(scene.goal);
  const lo = [0, 1, 2].map((k) => Math.min(...pts.map((p) => p[k])) - 0.1);
  const hi = [0, 1, 2].map((k) => Math.max(...pts.map((p) => p[k])) + 0.1);
  return { lo, hi };
}

/** Draw `scene` (a message, see cleanScene) into `canvas`: top view left, side view right. */
export function drawScene(canvas, message) {
  const scene = cleanScene(message);
  const dpr = window.devicePixelRatio || 1;
  const cssW = canvas.clientWidth || canvas.width;
  const cssH = Math.round(cssW / 2);
  canvas.width = Math.round(cssW * dpr);
  canvas.height = Math.round(cssH * dpr);
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, cssW, cssH);

  const { lo, hi } = bounds(scene);
  const panelW = cssW / 2;
  const pad = { l: 14, r: 14, t: 24, b: 22 };
  const spanX = hi[0] - lo[0];
  const scale = Math.min(
    (panelW - pad.l - pad.r) / spanX,
    (cssH - pad.t - pad.b) / (hi[1] - lo[1]),
    (cssH - pad.t - pad.b) / (hi[2] - lo[2]),
  );
  const views = [
    { title: "Top (x, y)", vAxis: 1, left: 0 },
    { title: "Side (x, z)", vAxis: 2, left: panelW },
  ];
  for (const view of views) {
    const v = view.vAxis;
    const cx = view.left + panelW / 2;
    const cy = pad.t + (cssH - pad.t - pad.b) / 2;
    const midX = (lo[0] + hi[0]) / 2;
    const midV = (lo[v] + hi[v]) / 2;
    const P = (p) => [cx + (p[0] - midX) * scale, cy - (p[v] - midV) * scale];
    ctx.save();
    ctx.beginPath();
    ctx.rect(view.left, 0, panelW, cssH);
    ctx.clip();
    drawGrid(ctx, P, lo, hi, v);
    if (scene.table) drawTable(ctx, P, scene.table, v);
    ctx.fillStyle = COLORS.occupied;
    const cell = Math.max(2, scene.voxel * scale);
    for (const p of scene.occupied) {
      const [x, y] = P(p);
      ctx.fillRect(x - cell / 2, y - cell / 2, cell, cell);
    }
    for (const c of scene.capsules) {
      const [ax, ay] = P(c.a);
      const [bx, by] = P(c.b);
      ctx.lineCap = "round";
      ctx.strokeStyle = COLORS.person;
      ctx.lineWidth = Math.max(2, 2 * c.r * scale);
      ctx.beginPath();
      ctx.moveTo(ax, ay);
      ctx.lineTo(bx + 0.01, by);
      ctx.stroke();
    }
    if (scene.robot.length) {
      ctx.strokeStyle = COLORS.robot;
      ctx.lineWidth = Math.max(3, 0.05 * scale);
      ctx.lineJoin = ctx.lineCap = "round";
      ctx.beginPath();
      scene.robot.forEach((p, i) => (i ? ctx.lineTo(...P(p)) : ctx.moveTo(...P(p))));
      ctx.stroke();
      for (const p of scene.robot) {
        const [x, y] = P(p);
        ctx.beginPath();
        ctx.arc(x, y, Math.max(2, 0.012 * scale), 0, 2 * Math.PI);
        ctx.fillStyle = COLORS.joint;
        ctx.fill();
      }
    }
    if (scene.goal) {
      const [x, y] = P(scene.goal);
      ctx.strokeStyle = COLORS.goal;
      ctx.lineWidth = 2.5;
      ctx.beginPath();
      ctx.arc(x, y, 7, 0, 2 * Math.PI);
      ctx.moveTo(x - 11, y); ctx.lineTo(x + 11, y); ctx.moveTo(x, y - 11); ctx.lineTo(x, y + 11);
      ctx.stroke();
    }
    ctx.fillStyle = COLORS.text;
    ctx.font = "600 12px system-ui, sans-serif";
    ctx.fillText(view.title, view.left + 8, 15);
    ctx.restore();
  }
  // divider and a 0.5 m scale bar
  ctx.strokeStyle = COLORS.axis;
  ctx.lineWidth = 1;
  ctx.beginPath();
  ctx.moveTo(panelW, 4);
  ctx.lineTo(panelW, cssH - 4);
  ctx.stroke();
  ctx.lineWidth = 2;
  ctx.beginPath();
  ctx.moveTo(10, cssH - 8);
  ctx.lineTo(10 + 0.5 * scale, cssH - 8);
  ctx.stroke();
  ctx.fillStyle = COLORS.text;
  ctx.font = "11px system-ui, sans-serif";
  ctx.fillText("0.5 m", 14 + 0.5 * scale, cssH - 4);
  return scene;
}

function drawGrid(ctx, P, lo, hi, v) {
  const step = 0.25;
  ctx.lineWidth = 1;
  for (let x = Math.ceil(lo[0] / step) * step; x <= hi[0]; x += step) {
    const [sx] = P([x, 0, 0]);
    ctx.strokeStyle = Math.abs(x) < 1e-9 ? COLORS.axis : COLORS.grid;
    ctx.beginPath();
    ctx.moveTo(sx, P([0, hi[1], hi[2]])[1] - 1000);
    ctx.lineTo(sx, 4000);
    ctx.stroke();
  }
  for (let w = Math.ceil(lo[v] / step) * step; w <= hi[v]; w += step) {
    const p = [0, 0, 0];
    p[v] = w;
    const [, sy] = P(p);
    ctx.strokeStyle = Math.abs(w) < 1e-9 ? COLORS.axis : COLORS.grid;
    ctx.beginPath();
    ctx.moveTo(-4000, sy);
    ctx.lineTo(4000, sy);
    ctx.stroke();
  }
}

function drawTable(ctx, P, table, v) {
  const z = table.z_top ?? 0;
  const lo = [table.x[0], table.y[0], z - (table.thickness ?? 0.04)];
  const hi = [table.x[1], table.y[1], z];
  const [x0, y0] = P(lo);
  const [x1, y1] = P(hi);
  ctx.fillStyle = COLORS.table;
  ctx.fillRect(Math.min(x0, x1), Math.min(y0, y1), Math.abs(x1 - x0), Math.max(3, Math.abs(y1 - y0)));
}
