// The operator view: the task camera large, the assist banner over it, modes, stop and release.
"use strict";

(() => {
  const $ = (id) => document.getElementById(id);
  const camera = $("camera");
  const stage = $("stage");
  let shownSeq = 0;
  let loading = false;
  const POLL_MS = 100; // the server re-encodes at its camera rate; the page fetches only a frame it has not shown

  // The newest camera frame, fetched only when there is a new one and the previous one has loaded.
  function pollCamera() {
    const view = window.asa.view;
    if (view && !loading && view.camera.seq && view.camera.seq !== shownSeq) {
      loading = true;
      const seq = view.camera.seq;
      camera.onload = () => { shownSeq = seq; loading = false; $("camera-missing").style.display = "none"; };
      camera.onerror = () => { loading = false; };
      camera.src = `/camera.jpg?seq=${seq}`;
    }
    setTimeout(pollCamera, POLL_MS);
  }

  function render(view) {
    ASA.bindSound($("sound"), view.sound);
    ASA.renderBanners($("banners"), view, stage);
    ASA.renderModes($("modes"), view);
    $("trial").textContent = ASA.trialText(view.trial);
    const stop = $("stop-overlay");
    stop.classList.toggle("on", view.stop.active);
    stop.textContent = view.stop.active
      ? `STOP ACTIVE \u2014 ${Object.entries(view.stop.sources).map(([s, r]) => `${s}: ${r}`).join("; ")}`
      : "";
    const last = view.notices[view.notices.length - 1];
    const notices = $("notices");
    notices.textContent = last ? last.text : "";
    notices.className = last ? last.level : "";
  }

  ASA.onView(render);
  ASA.bindStop($("stop"), $("release"));
  ASA.connect();
  pollCamera();
  window.addEventListener("keydown", (ev) => {
    if (ev.key === "Escape") $("stop").click(); // Esc is the keyboard stop
  });
})();
