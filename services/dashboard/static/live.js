// ASA dashboard, shared by both views: the live stream (SSE), the timeline points, the assist banner,
// the optional beep and the stop buttons. `window.asa` exposes the live state (the browser test reads it).
"use strict";

const asa = (window.asa = {
  view: null,            // the latest view model (services/dashboard/view.py: DashboardView)
  points: [],            // timeline points: [seq, t_ms, p_adverse, available, ...p_states(7), ...r_categories(3)]
  epoch: null,
  frames: 0,
  connected: false,
  bannerLog: [],         // {episode_id, phase, t_dom, t_frame}: epoch ms when a banner phase was put on screen
  sound: false,
  listeners: [],
});

const BANNER_LOG_MAX = 200;
const HEADLINES = {
  starting: "taking over",
  active: "assist moving",
  completed: "handed back \u2014 you have control",
  aborted: "stopped \u2014 you have control",
  refused: "cancelled \u2014 you have control",
};

function el(tag, cls, text) {
  const e = document.createElement(tag);
  if (cls) e.className = cls;
  if (text !== undefined) e.textContent = text;
  return e;
}

function nowEpochMs() {
  return performance.timeOrigin + performance.now();
}

function mergeTimeline(tl, windowS) {
  if (tl.full || tl.epoch !== asa.epoch) asa.points = tl.points.slice();
  else if (tl.points.length) asa.points.push(...tl.points);
  asa.epoch = tl.epoch;
  if (asa.points.length) {
    const oldest = asa.points[asa.points.length - 1][1] - windowS * 1000;
    let i = 0;
    while (i < asa.points.length && asa.points[i][1] < oldest) i++;
    if (i) asa.points.splice(0, i);
  }
}

function onFrame(frame) {
  asa.frames++;
  asa.view = frame.view;
  mergeTimeline(frame.timeline, frame.view.window_s);
  for (const fn of asa.listeners) fn(frame.view);
}

function connect() {
  const status = document.getElementById("conn");
  const source = new EventSource("/events");
  source.onopen = () => { asa.connected = true; status && status.classList.add("ok"); };
  source.onerror = () => { asa.connected = false; status && status.classList.remove("ok"); };
  source.onmessage = (ev) => onFrame(JSON.parse(ev.data));
}

function onView(fn) {
  asa.listeners.push(fn);
}

// ---- sound: a WebAudio beep, off by default; the AudioContext is made on the toggle's click (a user gesture)
let audio = null;
function beep(rising) {
  if (!asa.sound || !audio) return;
  const t = audio.currentTime;
  [0, 0.18].forEach((dt, i) => {
    const osc = audio.createOscillator();
    const gain = audio.createGain();
    osc.frequency.value = (rising ? [660, 990] : [990, 660])[i];
    gain.gain.setValueAtTime(0.0001, t + dt);
    gain.gain.exponentialRampToValueAtTime(0.3, t + dt + 0.02);
    gain.gain.exponentialRampToValueAtTime(0.0001, t + dt + 0.16);
    osc.connect(gain).connect(audio.destination);
    osc.start(t + dt);
    osc.stop(t + dt + 0.17);
  });
}

function bindSound(input, initial) {
  if (!input || input.dataset.bound) return;
  input.dataset.bound = "1";
  input.checked = asa.sound = Boolean(initial);
  input.addEventListener("change", () => {
    asa.sound = input.checked;
    if (asa.sound && !audio) audio = new (window.AudioContext || window.webkitAudioContext)();
    if (asa.sound) beep(true);
  });
}

// ---- the banner
const shownPhases = new Map(); // pair → "episode_id/phase" last put on screen

function bannerElement(b) {
  const phase = b.phase === "ended" ? b.state : b.phase;
  const box = el("div", `banner phase-${b.phase} level-${b.level} pair-${b.pair}`);
  box.dataset.pair = b.pair;
  box.dataset.episode = b.episode_id;
  box.dataset.phase = b.phase;
  const side = { left: `\u25C0 left arm`, right: `right arm \u25B6` }[b.pair] || `${b.pair} arm`;
  box.append(el("div", "headline", `assist \u00B7 ${side}`));
  box.append(el("div", "phase", HEADLINES[phase] || phase));
  box.append(el("div", "what", b.what));
  const why = b.phase === "ended" && b.detail ? `Why: ${b.why} \u2014 ${b.detail}` : `Why: ${b.why}`;
  box.append(el("div", "why", why));
  if (b.phase === "active") {
    const bar = el("div", "bar");
    const fill = el("div");
    fill.style.width = `${Math.round(100 * Math.max(0, Math.min(1, b.progress)))}%`;
    bar.append(fill);
    box.append(bar);
  }
  return box;
}

function renderBanners(container, view, stage) {
  const banners = view.banners;
  const key = JSON.stringify(banners);
  if (container.dataset.key === key) return;
  container.dataset.key = key;
  container.replaceChildren(...banners.map(bannerElement));
  let changed = false;
  for (const b of banners) {
    const tag = `${b.episode_id}/${b.phase}`;
    if (shownPhases.get(b.pair) === tag) continue;
    shownPhases.set(b.pair, tag);
    changed = true;
    const entry = { episode_id: b.episode_id, pair: b.pair, phase: b.phase, t_dom: nowEpochMs(), t_frame: null };
    asa.bannerLog.push(entry);
    if (asa.bannerLog.length > BANNER_LOG_MAX) asa.bannerLog.shift();
    requestAnimationFrame(() => { entry.t_frame = nowEpochMs(); });
    beep(b.phase !== "ended");
  }
  if (stage) {
    const top = banners.find((b) => b.phase !== "ended") || banners[0];
    stage.classList.remove("alert-starting", "alert-active", "alert-ended", "alert-warning");
    if (top) stage.classList.add(top.phase === "ended" && top.level === "warning" ? "alert-warning" : `alert-${top.phase}`);
    if (changed) { stage.classList.remove("flash"); void stage.offsetWidth; stage.classList.add("flash"); }
  }
  document.title = banners.length ? `\u26A0 ASSIST ${banners.map((b) => b.pair).join(" + ")} \u2014 ASA` : "ASA dashboard";
}

// ---- stop
async function sendStop(active) {
  const reply = await fetch("/api/stop", {
    method: "POST",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify({ active }),
  });
  if (!reply.ok) throw new Error(`stop request refused: ${reply.status} ${await reply.text()}`);
}

function bindStop(stopButton, releaseButton) {
  if (stopButton) stopButton.addEventListener("click", () => sendStop(true).catch((e) => alert(e.message)));
  if (releaseButton) releaseButton.addEventListener("click", () => sendStop(false).catch((e) => alert(e.message)));
}

function renderModes(container, view) {
  container.replaceChildren(...view.modes.map((m) => {
    const chip = el("span", `chip mode-${m.mode}`, `${m.pair}: ${m.mode}`);
    chip.title = m.reason;
    return chip;
  }));
}

function trialText(t) {
  if (!t.participant) return "no trial yet";
  const state = t.running ? "running" : t.success === true ? "done" : "closed";
  return `${t.participant} \u00B7 group ${t.group} \u00B7 task ${t.task} trial ${t.trial} \u00B7 ${Math.round(100 * t.progress)} % \u00B7 ${state}`;
}

window.ASA = { connect, onView, renderBanners, renderModes, bindSound, bindStop, trialText, el };
