// Canvas timelines for the experimenter view: stacked distributions, p_adverse with θ, episode lanes.
// x is event time: the last `window_s` before the view's clock, so a replay draws like a live session.
"use strict";

const STATE_COLOURS = {
  neutral: "#9aa0a6", focused: "#1a73e8", happy: "#34a853",
  fatigued: "#a142f4", frustrated: "#ea4335", stressed: "#fa7b17", sad: "#795548",
};
const CATEGORY_COLOURS = { neutral: "#9aa0a6", productive: "#1a73e8", adverse: "#ea4335" };
const EPISODE_COLOURS = {
  triggered: "#ffb000", requested: "#ffb000", accepted: "#ffb000", running: "#0a84ff",
  completed: "#1f9d55", aborted: "#d93025", refused: "#6b7280",
};
const PAD_L = 34, PAD_R = 8, PAD_T = 6, PAD_B = 16;
const MAX_COLUMN_MS = 500; // a gap in the estimates stays visible as a gap

function setup(canvas) {
  const dpr = window.devicePixelRatio || 1;
  if (!canvas.dataset.cssHeight) canvas.dataset.cssHeight = canvas.getAttribute("height");
  const cssH = Number(canvas.dataset.cssHeight);
  const w = Math.max(100, canvas.clientWidth);
  canvas.width = Math.round(w * dpr);
  canvas.height = Math.round(cssH * dpr);
  canvas.style.height = `${cssH}px`;
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, w, cssH);
  return { ctx, w, h: cssH, plotW: w - PAD_L - PAD_R, plotH: cssH - PAD_T - PAD_B };
}

function axis(c, view) {
  const t1 = view.clock_ms, span = view.window_s * 1000, t0 = t1 - span;
  const x = (t) => PAD_L + ((t - t0) / span) * c.plotW;
  const { ctx } = c;
  ctx.strokeStyle = "#2c333d";
  ctx.fillStyle = "#9aa0a6";
  ctx.font = "10px system-ui, sans-serif";
  ctx.lineWidth = 1;
  for (let s = 0; s <= view.window_s; s += 10) {
    const xs = x(t1 - s * 1000);
    ctx.beginPath(); ctx.moveTo(xs, PAD_T); ctx.lineTo(xs, PAD_T + c.plotH); ctx.stroke();
    ctx.fillText(s ? `\u2212${s} s` : "now", xs - 12, c.h - 4);
  }
  return { x, t0, t1 };
}

function yAxis(c, ticks) {
  const { ctx } = c;
  const y = (v) => PAD_T + (1 - v) * c.plotH;
  ctx.fillStyle = "#9aa0a6";
  for (const v of ticks) ctx.fillText(v.toFixed(1), 4, y(v) + 3);
  return y;
}

// Stacked columns, one per estimate, `offset` is where the distribution starts inside a point.
function drawStacked(canvas, view, points, names, colours, offset) {
  const c = setup(canvas);
  const { x } = axis(c, view);
  const y = yAxis(c, [0, 0.5, 1]);
  const { ctx } = c;
  for (let i = 0; i < points.length; i++) {
    const p = points[i];
    const next = i + 1 < points.length ? points[i + 1][1] : view.clock_ms;
    const x0 = x(p[1]), x1 = x(Math.min(next, p[1] + MAX_COLUMN_MS));
    if (x1 < PAD_L) continue;
    ctx.globalAlpha = p[3] ? 1 : 0.25; // an unavailable estimate is a uniform placeholder: drawn faint
    let acc = 0;
    names.forEach((name, k) => {
      const v = p[offset + k];
      ctx.fillStyle = colours[name];
      ctx.fillRect(Math.max(PAD_L, x0), y(acc + v), Math.max(1, x1 - Math.max(PAD_L, x0) + 0.5), y(acc) - y(acc + v));
      acc += v;
    });
  }
  ctx.globalAlpha = 1;
}

function episodeSpans(view) {
  return view.episodes.map((e) => ({ ...e, end: e.t_end_ms === null ? view.clock_ms : e.t_end_ms }));
}

function drawAdverse(canvas, view, points) {
  const c = setup(canvas);
  const { x, t0 } = axis(c, view);
  const y = yAxis(c, [0, view.theta, 1]);
  const { ctx } = c;
  for (const e of episodeSpans(view)) {
    if (e.end < t0) continue;
    ctx.fillStyle = "rgba(10, 132, 255, 0.18)";
    ctx.fillRect(Math.max(PAD_L, x(e.t_start_ms)), PAD_T, Math.max(2, x(e.end) - Math.max(PAD_L, x(e.t_start_ms))), c.plotH);
  }
  ctx.fillStyle = "rgba(234, 67, 53, 0.10)";
  ctx.fillRect(PAD_L, PAD_T, c.plotW, y(view.theta) - PAD_T);
  ctx.strokeStyle = "#ea4335";
  ctx.setLineDash([6, 4]);
  ctx.beginPath(); ctx.moveTo(PAD_L, y(view.theta)); ctx.lineTo(PAD_L + c.plotW, y(view.theta)); ctx.stroke();
  ctx.setLineDash([]);
  ctx.strokeStyle = "#fce8b2";
  ctx.lineWidth = 2;
  ctx.beginPath();
  let prev = null;
  for (const p of points) {
    if (p[1] < t0) continue;
    const gap = prev === null || p[1] - prev > 2 * MAX_COLUMN_MS;
    if (gap) ctx.moveTo(x(p[1]), y(p[2])); else ctx.lineTo(x(p[1]), y(p[2]));
    prev = p[1];
  }
  ctx.stroke();
}

function drawEpisodes(canvas, view) {
  const c = setup(canvas);
  const { x, t0 } = axis(c, view);
  const { ctx } = c;
  const lanes = ["left", "right"];
  const laneH = c.plotH / lanes.length;
  lanes.forEach((pair, i) => {
    ctx.fillStyle = "#9aa0a6";
    ctx.fillText(pair, 2, PAD_T + laneH * i + laneH / 2 + 3);
  });
  for (const e of episodeSpans(view)) {
    const lane = lanes.indexOf(e.pair);
    if (lane < 0 || e.end < t0) continue;
    const x0 = Math.max(PAD_L, x(e.t_start_ms));
    ctx.fillStyle = EPISODE_COLOURS[e.state] || "#9aa0a6";
    ctx.fillRect(x0, PAD_T + laneH * lane + 2, Math.max(3, x(e.end) - x0), laneH - 4);
  }
}

function legend(container, names, colours) {
  if (container.childElementCount) return;
  for (const n of names) {
    const item = document.createElement("span");
    const swatch = document.createElement("i");
    swatch.style.background = colours[n];
    item.append(swatch, n);
    container.append(item);
  }
}

window.ASACharts = { drawStacked, drawAdverse, drawEpisodes, legend, STATE_COLOURS, CATEGORY_COLOURS };
