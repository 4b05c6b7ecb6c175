// The experimenter view: timelines, modalities, trial progress and state shares, episodes, modes, health.
"use strict";

(() => {
  const $ = (id) => document.getElementById(id);
  const { el } = ASA;
  const C = window.ASACharts;
  let drawPending = false;

  function row(cells, header) {
    const tr = el("tr");
    for (const cell of cells) {
      const [text, cls] = Array.isArray(cell) ? cell : [cell, ""];
      tr.append(el(header ? "th" : "td", cls, String(text)));
    }
    return tr;
  }

  function table(id, header, rows) {
    $(id).replaceChildren(row(header, true), ...rows.map((r) => row(r)));
  }

  const yes = (v) => (v === true ? ["yes", "ok"] : v === false ? ["no", "bad"] : ["?", "unknown"]);
  const secs = (ms) => `${(ms / 1000).toFixed(1)} s`;

  function renderAffect(view) {
    const a = view.affect;
    const items = [
      ["operator", a.operator || "\u2014"],
      ["state", a.available ? `${a.state} (${a.category})` : "no modality available"],
      ["p_adverse", `${a.p_adverse.toFixed(3)} (θ ${view.theta.toFixed(2)})`],
      ["model", a.model_id || "\u2014"],
    ];
    for (const [name, ok] of Object.entries(a.modalities)) {
      items.push([name.replace("_", " "), ok ? "available" : `missing: ${a.reasons[name] || "no reason given"}`]);
    }
    $("affect").replaceChildren(...items.flatMap(([k, v]) => [el("span", "muted", k), el("span", v.startsWith("missing") ? "bad" : "", v)]));
  }

  function renderTrial(view) {
    const t = view.trial;
    const box = $("trial-panel");
    const kv = el("div", "kv");
    const items = [
      ["trial", ASA.trialText(t)],
      ["elapsed", `${t.elapsed_s.toFixed(1)} s`],
      ["sub-goal", t.subgoal || "\u2014"],
      ["errors", String(t.errors)],
      ["last event", t.last_kind ? `${t.last_kind}${t.last_detail ? `: ${t.last_detail}` : ""}` : "\u2014"],
      ["estimates", String(t.estimates)],
    ];
    kv.append(...items.flatMap(([k, v]) => [el("span", "muted", k), el("span", "", v)]));
    const bar = el("div", "progress");
    const fill = el("div");
    fill.style.width = `${Math.round(100 * t.progress)}%`;
    bar.append(fill);
    const shares = el("div", "shares");
    shares.id = "shares";
    for (const c of view.categories) {
      const share = t.shares[c] || 0;
      const part = el("div", "", share >= 0.2 ? `${c} ${Math.round(100 * share)} %` : "");
      part.style.width = `${100 * share}%`;
      part.style.background = C.CATEGORY_COLOURS[c];
      part.title = `${c}: ${(100 * share).toFixed(1)} %`;
      part.dataset.category = c;
      part.dataset.share = String(share);
      shares.append(part);
    }
    const since = t.participant ? "state proportions this trial" : "state proportions since the dashboard started";
    box.replaceChildren(kv, el("div", "label", "task progress"), bar, el("div", "label", since), shares);
  }

  function renderTables(view) {
    table("modes-table", ["pair", "mode", "reason", "episode"], view.modes.map((m) => [m.pair, m.mode, [m.reason, "wrap"], m.episode_id]));
    const recent = view.episodes.slice(-12).reverse();
    table("episodes", ["episode", "pair", "policy", "state", "why", "end", "duration"], recent.map((e) => [
      e.episode_id, e.pair, e.policy, e.state, [e.why, "wrap"], [e.end_reason, "wrap"],
      [e.t_end_ms === null ? "open" : secs(e.t_end_ms - e.t_start_ms), "num"],
    ]));
    table("services", ["service", "alive", "status", ["rx Hz", "num"], ["tx Hz", "num"], ["drops", "num"],
      ["dec. err", "num"], ["RSS MB", "num"], ["CPU %", "num"], ["lag p99", "num"]], view.services.map((s) => [
      s.name, yes(s.alive), s.reported ? [s.stale ? "stale" : s.status, s.stale || s.status !== "ok" ? "bad" : "ok"] : ["no report", "unknown"],
      [s.rx_hz, "num"], [s.tx_hz, "num"], [s.drops, s.drops ? "num bad" : "num"], [s.decode_errors, s.decode_errors ? "num bad" : "num"],
      [s.rss_mb, "num"], [s.cpu_percent, "num"], [`${s.loop_lag_p99_ms} ms`, "num"],
    ]));
    table("devices", ["device", "kind", "side", "available", "reason", ["Hz", "num"]], view.devices.map((d) => [
      d.device_id, d.kind, d.side || "", yes(d.available), [d.reason, "wrap"], [d.rate_hz, "num"],
    ]));
  }

  function draw() {
    drawPending = false;
    const view = window.asa.view;
    if (!view) return;
    const points = window.asa.points;
    C.drawStacked($("chart-states"), view, points, view.states, C.STATE_COLOURS, 4);
    C.drawStacked($("chart-categories"), view, points, view.categories, C.CATEGORY_COLOURS, 4 + view.states.length);
    C.drawAdverse($("chart-adverse"), view, points);
    C.drawEpisodes($("chart-episodes"), view);
  }

  function render(view) {
    ASA.bindSound($("sound"), view.sound);
    ASA.renderBanners($("banners"), view, null);
    ASA.renderModes($("modes"), view);
    $("site").textContent = `site ${view.site}`;
    $("trial").textContent = ASA.trialText(view.trial);
    $("window").textContent = `(last ${view.window_s} s)`;
    $("theta").textContent = `(θ = ${view.theta} from ${view.theta_source})`;
    const stop = $("stop-state");
    stop.textContent = view.stop.active ? `STOP: ${Object.keys(view.stop.sources).join(", ")}` : "no stop";
    stop.className = view.stop.active ? "chip mode-stopped" : "chip";
    C.legend($("legend-states"), view.states, C.STATE_COLOURS);
    C.legend($("legend-categories"), view.categories, C.CATEGORY_COLOURS);
    renderAffect(view);
    renderTrial(view);
    renderTables(view);
    if (!drawPending) { drawPending = true; requestAnimationFrame(draw); }
  }

  ASA.onView(render);
  ASA.bindStop($("stop"), $("release"));
  window.addEventListener("resize", () => requestAnimationFrame(draw));
  ASA.connect();
})();
