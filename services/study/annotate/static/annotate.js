// ASA session review: one flagged moment per screen; the face clip plays in a loop, keys 1–7 answer.
"use strict";

const HINTS = {
  neutral: "calm, nothing special", focused: "concentrating on the task", happy: "pleased, enjoying it",
  fatigued: "tired, low energy", frustrated: "annoyed, things not working", stressed: "tense, under pressure",
  sad: "down, unhappy",
};
const $ = (id) => document.getElementById(id);
const state = { review: null, index: 0, clip: null, images: [], playing: true, t0: 0, playFrom: 0, raf: 0 };
window.annotate = { ready: false, index: -1, framesShown: 0, clip: null, review: null, view: "loading" };

async function api(path, body) {
  const opts = body === undefined ? {} :
    { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) };
  const res = await fetch(path, opts);
  const data = await res.json();
  if (!res.ok) throw new Error(data.error || res.statusText);
  return data;
}

function showError(err) {
  $("error").textContent = "Something went wrong: " + err.message + " — please tell the experimenter.";
  $("error").hidden = false;
}

function clock(t) {
  const s = Math.max(0, Math.round(t)), m = Math.floor(s / 60);
  return `${m}:${String(s % 60).padStart(2, "0")}`;
}

function show(view) {
  for (const v of ["review", "done", "closed"]) $(v).hidden = v !== view;
  window.annotate.view = view;
}

function progress() {
  const r = state.review, n = r.flags.length;
  $("progress-bar").style.width = n ? `${(100 * r.answered) / n}%` : "100%";
  $("progress-text").textContent = window.annotate.view === "review"
    ? `Moment ${state.index + 1} of ${n} · ${r.answered} answered` : `${r.answered} of ${n} answered`;
}

function buildButtons() {
  const box = $("states");
  box.textContent = "";
  state.review.states.forEach((s, k) => {
    const b = document.createElement("button");
    b.className = `category-${s.category}`;
    b.dataset.state = s.name;
    b.innerHTML = `<span class="key">${k + 1}</span><span>${s.name[0].toUpperCase() + s.name.slice(1)}</span>` +
      `<span class="hint muted">${HINTS[s.name] || ""}</span>`;
    b.addEventListener("click", () => answer(s.name));
    box.appendChild(b);
  });
}

async function open(index) {
  const n = state.review.flags.length;
  if (index >= n) return finishView();
  state.index = Math.max(0, index);
  const clip = await api(`/api/clip/${state.index}`);
  state.clip = clip;
  show("review");
  $("when").textContent = `${clock(clip.t_s)} into task ${clip.task}, trial ${clip.trial}`;
  const ul = $("reasons");
  ul.textContent = "";
  for (const r of clip.reasons) {
    const li = document.createElement("li");
    li.textContent = r.text;
    ul.appendChild(li);
  }
  const e = clip.estimate;
  $("said").textContent = e ? `The system guessed: ${e.state} (adverse ${Math.round(100 * e.p_adverse)} %)`
    : "The system had no guess at this moment.";
  for (const b of $("states").children) b.classList.toggle("chosen", b.dataset.state === clip.answer);
  state.images = clip.frames.map(([t, id]) => { const img = new Image(); img.src = `/frame/${id}.jpg`; return [t, img]; });
  $("no-video").hidden = state.images.length > 0;
  $("face").hidden = state.images.length === 0;
  window.annotate.index = state.index;
  window.annotate.clip = clip;
  window.annotate.framesShown = 0;
  progress();
  play(true);
}

function play(fromStart) {
  cancelAnimationFrame(state.raf);
  if (fromStart) state.playFrom = state.clip.window[0];
  state.playing = true;
  state.t0 = performance.now();
  $("play").textContent = "Pause";
  state.raf = requestAnimationFrame(tick);
}

function pause() {
  cancelAnimationFrame(state.raf);
  state.playFrom = currentTime();
  state.playing = false;
  $("play").textContent = "Play";
}

function currentTime() {
  const [lo, hi] = state.clip.window;
  if (!state.playing) return state.playFrom;
  const span = Math.max(hi - lo, 0.001) + 1.0; // one second of rest on the last frame before the loop
  return lo + (((state.playFrom - lo) + (performance.now() - state.t0) / 1000) % span);
}

function tick() {
  const t = Math.min(currentTime(), state.clip.window[1]);
  let shown = null;
  for (const [ft, img] of state.images) { if (ft <= t) shown = img; else break; }
  if (!shown && state.images.length) shown = state.images[0][1];
  const face = $("face");
  if (shown && face.src !== shown.src) { face.src = shown.src; window.annotate.framesShown += 1; }
  $("clock").textContent = Math.abs(t) < 0.25 ? "the moment" : (t < 0 ? `${(-t).toFixed(1)} s before` : `${t.toFixed(1)} s after`);
  $("video").classList.toggle("at-moment", Math.abs(t) < 0.5);
  drawChart(t);
  if (state.playing) state.raf = requestAnimationFrame(tick);
}

function drawChart(cursor) {
  const c = $("chart"), g = c.getContext("2d"), clip = state.clip;
  const [lo, hi] = clip.window, W = c.width, H = c.height, pad = 8;
  const x = (t) => pad + ((t - lo) / Math.max(hi - lo, 0.001)) * (W - 2 * pad);
  g.clearRect(0, 0, W, H);
  const line = (pts, y, colour) => {
    if (!pts.length) return;
    g.strokeStyle = colour; g.lineWidth = 2.5; g.beginPath();
    pts.forEach(([t, v], k) => (k ? g.lineTo(x(t), y(v)) : g.moveTo(x(t), y(v))));
    g.stroke();
  };
  line(clip.p_adverse, (v) => H - pad - v * (H - 2 * pad), "#b39ddb");
  const hr = clip.hr_bpm.map(([, v]) => v);
  if (hr.length) {
    const a = Math.min(...hr) - 5, b = Math.max(...hr) + 5;
    line(clip.hr_bpm, (v) => H - pad - ((v - a) / (b - a)) * (H - 2 * pad), "#ff6d6d");
    g.fillStyle = "#ff6d6d"; g.font = "13px system-ui";
    g.fillText(`${Math.round(hr[hr.length - 1])} bpm`, W - 70, 16);
  }
  g.strokeStyle = "#ffb000"; g.lineWidth = 3; g.beginPath(); g.moveTo(x(0), 0); g.lineTo(x(0), H); g.stroke();
  g.strokeStyle = "rgba(255,255,255,.8)"; g.lineWidth = 1; g.beginPath(); g.moveTo(x(cursor), 0);
  g.lineTo(x(cursor), H); g.stroke();
}

async function answer(name) {
  if (state.busy) return; // a second key press before the first answer is saved
  state.busy = true;
  try {
    state.review = await api("/api/answer", { index: state.index, state: name });
    window.annotate.review = state.review;
    const later = state.review.flags.findIndex((f, k) => k > state.index && f.answer === null);
    await open(later >= 0 ? later : state.review.continue_at); // the next unanswered; all answered: done
  } catch (err) { showError(err); } finally { state.busy = false; }
}

function finishView() {
  cancelAnimationFrame(state.raf);
  show("done");
  const r = state.review, missing = r.flags.length - r.answered;
  $("done-text").textContent = missing ? `You skipped ${missing} of ${r.flags.length} moments.`
    : `You answered all ${r.flags.length} moments.`;
  $("to-unanswered").hidden = missing === 0;
  progress();
}

async function finish() {
  try {
    await api("/api/finish", {});
    show("closed");
  } catch (err) { showError(err); }
}

document.addEventListener("keydown", (ev) => {
  if (ev.ctrlKey || ev.metaKey || ev.altKey || window.annotate.view !== "review") return;
  if (ev.repeat) { ev.preventDefault(); return; } // a held key answers one moment, not every next one
  const k = ev.key;
  if (/^[1-7]$/.test(k)) answer(state.review.states[Number(k) - 1].name);
  else if (k === "ArrowRight" || k === "s" || k === "S") open(state.index + 1);
  else if ((k === "ArrowLeft" || k === "b" || k === "B") && state.index > 0) open(state.index - 1);
  else if (k === " ") { state.playing ? pause() : play(false); }
  else if (k === "r" || k === "R") play(true);
  else return;
  ev.preventDefault();
});

$("play").addEventListener("click", () => (state.playing ? pause() : play(false)));
$("replay").addEventListener("click", () => play(true));
$("skip").addEventListener("click", () => open(state.index + 1));
$("back").addEventListener("click", () => { if (state.index > 0) open(state.index - 1); });
$("to-unanswered").addEventListener("click", () => open(state.review.continue_at));
$("finish").addEventListener("click", finish);

(async () => {
  try {
    state.review = await api("/api/review");
    window.annotate.review = state.review;
    buildButtons();
    await open(state.review.continue_at);
    window.annotate.ready = true;
  } catch (err) { showError(err); }
})();
