// ergocap live dashboard: one card per worker (3D skeleton, joint gauges with their
// thresholds, time in each zone, running scores), warnings with sound. Plain JS and
// Canvas 2D, served by the service: the page loads nothing from the network.
"use strict";
(function () {
  const TOKEN = window.ERGOCAP_TOKEN || new URLSearchParams(location.search).get("token") || "";
  const ZCOL = ["#2e9d5b", "#c9b32a", "#e07b24", "#d23c3c", "#9b2f8f"];
  const $ = (s, el) => (el || document).querySelector(s);
  const state = { model: null, workers: {}, frames: 0, alerts: [], beeps: 0, connected: false, ws: null };
  // Exposed for the browser test and for debugging from the console.
  window.ergocap = state;

  function api(path, opts) {
    opts = opts || {};
    opts.headers = Object.assign({ "Authorization": "Bearer " + TOKEN, "Content-Type": "application/json" }, opts.headers || {});
    return fetch(path, opts).then(r => r.json().then(j => ({ ok: r.ok, status: r.status, body: j })));
  }

  // ---------------------------------------------------------------- sound
  let audio = null;
  function beep(danger) {
    if (!$("#sound").checked) return;
    try {
      audio = audio || new (window.AudioContext || window.webkitAudioContext)();
      if (audio.state === "suspended") audio.resume();
      const o = audio.createOscillator(), g = audio.createGain();
      o.frequency.value = danger ? 880 : 660; o.type = "square";
      g.gain.setValueAtTime(0.08, audio.currentTime);
      g.gain.exponentialRampToValueAtTime(0.0001, audio.currentTime + 0.35);
      o.connect(g); g.connect(audio.destination); o.start(); o.stop(audio.currentTime + 0.4);
      state.beeps++;
    } catch (e) { /* no audio device: the visual warning remains */ }
  }

  // ---------------------------------------------------------------- skeleton
  function project(p, view, w, h) {
    // VCS: x anterior, y left, z up. Seen from the front, turned by az about z, tilted by el.
    const ca = Math.cos(view.az), sa = Math.sin(view.az), ce = Math.cos(view.el), se = Math.sin(view.el);
    const x1 = p[0] * ca - p[1] * sa, y1 = p[0] * sa + p[1] * ca;
    const depth = x1 * ce + p[2] * se, up = p[2] * ce - x1 * se;
    const f = 2.6 / (3.2 - depth);  // perspective: camera 3.2 m in front
    const s = h * 0.42 * f;
    return [w / 2 + y1 * s, h * 0.5 - up * s, depth];
  }
  function drawSkeleton(wk) {
    const c = wk.canvas, ctx = c.getContext("2d");
    const W = c.width, H = c.height;
    ctx.fillStyle = "#0c1116"; ctx.fillRect(0, 0, W, H);
    // floor grid at the lowest point seen, for depth cues
    const pos = wk.positions;
    ctx.strokeStyle = "#1e2a35"; ctx.lineWidth = 1;
    const zf = wk.floor;
    for (let i = -2; i <= 2; i++) {
      const a = project([i * 0.4, -0.8, zf], wk.view, W, H), b = project([i * 0.4, 0.8, zf], wk.view, W, H);
      const c1 = project([-0.8, i * 0.4, zf], wk.view, W, H), d = project([0.8, i * 0.4, zf], wk.view, W, H);
      ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.moveTo(c1[0], c1[1]); ctx.lineTo(d[0], d[1]); ctx.stroke();
    }
    if (!pos || !state.model) {
      ctx.fillStyle = "#8a96a3"; ctx.font = "12px sans-serif";
      ctx.fillText(wk.calibrated ? "waiting for data" : "not calibrated", 10, 20);
      return;
    }
    const P = pos.map(p => (p && p[0] !== null) ? project(p, wk.view, W, H) : null);
    ctx.lineCap = "round";
    for (const [i, j] of state.model.bones) {
      const a = P[i], b = P[j];
      if (!a || !b) continue;
      const name = state.model.point_names[j] || "";
      ctx.strokeStyle = name.startsWith("left") ? "#5aa9e6" : name.startsWith("right") ? "#f2a541" : "#dfe6ec";
      ctx.lineWidth = 5 - Math.max(-1, Math.min(1, (a[2] + b[2]) / 2)) * 1.5;
      ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
    }
    ctx.fillStyle = "#fff";
    for (const p of P) if (p) { ctx.beginPath(); ctx.arc(p[0], p[1], 2.5, 0, 6.3); ctx.fill(); }
  }
  function attachDrag(wk) {
    let down = null;
    wk.canvas.addEventListener("pointerdown", e => { down = [e.clientX, e.clientY, wk.view.az, wk.view.el]; wk.canvas.setPointerCapture(e.pointerId); });
    wk.canvas.addEventListener("pointermove", e => {
      if (!down) return;
      wk.view.az = down[2] + (e.clientX - down[0]) * 0.01;
      wk.view.el = Math.max(-1.2, Math.min(1.2, down[3] + (e.clientY - down[1]) * 0.01));
      drawSkeleton(wk);
    });
    wk.canvas.addEventListener("pointerup", () => { down = null; });
  }

  // ---------------------------------------------------------------- gauges
  function gaugeRange(z) {
    const b = z.bounds_deg;
    const lo = z.absolute ? 0 : Math.min(-45, b[0] - 30);
    const hi = Math.max(b[b.length - 1] + 45, 90);
    return [lo, hi];
  }
  // A zone's colour is its risk level (0 neutral), not its position on the scale: an
  // extension zone below a neutral one is not "safer" because it is further left.
  function zoneOf(z, v) { let i = 0; for (const b of z.bounds_deg) if (v >= b) i++; return i; }
  function zoneColour(z, i) { const lv = z.levels || []; return ZCOL[Math.min(lv[i] !== undefined ? lv[i] : i, 4)]; }
  function buildGauge(z) {
    const [lo, hi] = gaugeRange(z);
    const el = document.createElement("div");
    el.className = "gauge"; el.dataset.angle = z.angle;
    const edges = [lo].concat(z.bounds_deg.filter(b => b > lo && b < hi)).concat([hi]);
    let segs = "";
    for (let i = 0; i < edges.length - 1; i++)
      segs += `<div class="seg" style="width:${(100 * (edges[i + 1] - edges[i]) / (hi - lo)).toFixed(2)}%;background:${zoneColour(z, zoneOf(z, (edges[i] + edges[i + 1]) / 2))}"></div>`;
    el.innerHTML = `<div class="lbl"><span>${z.angle.replace(/_/g, " ")}${z.absolute ? " |·|" : ""}</span><b class="val">–</b></div>
      <div class="bar" title="thresholds ${z.bounds_deg.join(", ")}°">${segs}<div class="needle" style="left:0"></div></div>
      <div class="zt" title="time in each zone"></div>`;
    return el;
  }
  function updateGauge(el, z, deg, exp) {
    const [lo, hi] = gaugeRange(z);
    const val = $(".val", el), needle = $(".needle", el);
    if (deg === null || deg === undefined) { val.textContent = "gap"; needle.style.display = "none"; }
    else {
      const v = z.absolute ? Math.abs(deg) : deg;
      val.textContent = deg.toFixed(0) + "°";
      needle.style.display = "";
      needle.style.left = (100 * (Math.max(lo, Math.min(hi, v)) - lo) / (hi - lo)).toFixed(1) + "%";
    }
    if (exp) {
      const tot = exp.time_s.reduce((a, b) => a + b, 0) + exp.uncovered_s;
      if (tot > 0) {
        let h = "";
        exp.time_s.forEach((t, i) => { h += `<div style="width:${(100 * t / tot).toFixed(2)}%;background:${zoneColour(z, i)}" title="${exp.zones[i]}: ${t.toFixed(1)} s"></div>`; });
        h += `<div style="width:${(100 * exp.uncovered_s / tot).toFixed(2)}%;background:#555" title="not covered: ${exp.uncovered_s.toFixed(1)} s"></div>`;
        $(".zt", el).innerHTML = h;
        $(".zt", el).title = exp.zones.map((n, i) => `${n}: ${exp.time_s[i].toFixed(1)} s`).join(" · ") + ` · not covered ${exp.uncovered_s.toFixed(1)} s`;
      }
    }
  }

  // ---------------------------------------------------------------- workers
  function workerCard(name) {
    const el = document.createElement("article");
    el.className = "worker"; el.dataset.worker = name;
    el.innerHTML = `<div class="whead"><span class="name"></span><span class="meta"></span><button class="cal">Calibrate</button></div>
      <div class="wbody"><canvas class="skel" width="200" height="260"></canvas><div class="gauges"></div></div>
      <div class="scores"></div><div class="wal"></div>`;
    $(".name", el).textContent = name;
    const wk = { name, el, canvas: $("canvas", el), view: { az: 0.5, el: 0.15 }, positions: null, floor: -1.0,
                 gauges: {}, calibrated: false, updates: 0 };
    for (const z of state.model.zones) {
      const g = buildGauge(z); wk.gauges[z.angle] = g; $(".gauges", el).appendChild(g);
    }
    $("button.cal", el).addEventListener("click", () => openCalibration(name));
    attachDrag(wk);
    $("#workers").appendChild(el);
    state.workers[name] = wk;
    return wk;
  }
  function onFrame(msg) {
    state.frames++;
    const names = Object.keys(msg.workers).sort();
    $("#summary").textContent = `${names.length} worker${names.length === 1 ? "" : "s"}` + (msg.source_done ? " · source ended" : "");
    for (const name of names) {
      const d = msg.workers[name];
      const wk = state.workers[name] || workerCard(name);
      wk.calibrated = d.calibrated;
      wk.updates++;
      const cov = d.coverage === null ? "–" : (100 * d.coverage).toFixed(1) + "%";
      $(".meta", wk.el).textContent = `${d.calibrated ? "" : "not calibrated · "}${d.frames} frames · lost ${d.lost} · coverage ${cov}` + (d.t !== undefined ? ` · t ${d.t.toFixed(1)} s` : "");
      if (d.positions) {
        wk.positions = d.positions;
        let zmin = 0; for (const p of d.positions) if (p && p[2] !== null && p[2] < zmin) zmin = p[2];
        wk.floor = Math.min(wk.floor, zmin);
        wk.lastPositions = d.positions;
      }
      drawSkeleton(wk);
      if (d.angles_deg) {
        state.model.zones.forEach(z => {
          const i = state.model.angle_names.indexOf(z.angle);
          updateGauge(wk.gauges[z.angle], z, d.angles_deg[i], d.exposure ? d.exposure[z.angle] : null);
        });
      }
      const sc = d.scores || {};
      $(".scores", wk.el).innerHTML = Object.keys(sc).sort().map(k =>
        `<span class="score" data-score="${k}">${k.replace(/_/g, " ")} <b>${sc[k] === null ? "–" : (Math.round(sc[k] * 100) / 100)}</b></span>`).join("");
      const act = d.active_alerts || [];
      wk.el.classList.toggle("alerting", act.length > 0);
      $(".wal", wk.el).textContent = act.length ? "⚠ " + act.join(", ") : "";
    }
  }
  function onAlert(a, fromHistory) {
    state.alerts.push(a);
    const li = document.createElement("li");
    li.className = (a.state === "cleared" ? "cleared " : "") + (a.severity || "warning");
    li.dataset.rule = a.rule;
    const when = a.sample_time_s !== null ? a.sample_time_s.toFixed(1) + " s" : "";
    li.innerHTML = `<b></b> <span></span><br><small></small>`;
    li.querySelector("b").textContent = `${a.worker} · ${a.state === "cleared" ? "cleared" : "⚠"} ${a.rule}`;
    li.querySelector("span").textContent = a.message;
    li.querySelector("small").textContent = `t ${when} · value ${a.value !== null ? a.value.toFixed(1) : "–"} (threshold ${a.threshold})`;
    $("#alerts").prepend(li);
    while ($("#alerts").children.length > 200) $("#alerts").lastChild.remove();
    if (a.state === "raised" && !fromHistory) {
      const b = $("#banner");
      b.textContent = `⚠ ${a.worker}: ${a.message}`;
      b.classList.remove("hidden");
      clearTimeout(state.bannerTimer);
      state.bannerTimer = setTimeout(() => b.classList.add("hidden"), 6000);
      beep(a.severity === "danger");
    }
  }

  // ---------------------------------------------------------------- connection
  // Auth (issue 11): the WebSocket goes by the page's session cookie, never a token in its URL.
  function wsUrl() {
    return `${location.protocol === "https:" ? "wss:" : "ws:"}//${location.host}/ws`;
  }

  function connect() {
    const ws = new WebSocket(wsUrl());
    state.ws = ws;
    ws.onopen = () => { state.connected = true; $("#conn").textContent = "live"; $("#conn").className = "pill on"; };
    ws.onclose = () => {
      state.connected = false; $("#conn").textContent = "disconnected"; $("#conn").className = "pill off";
      setTimeout(connect, 1000);
    };
    ws.onmessage = ev => {
      const m = JSON.parse(ev.data);
      if (m.type === "hello") {
        state.model = m.model;
        if (!state.helloSeen) (m.alerts || []).forEach(a => onAlert(a, true));
        state.helloSeen = true;
      } else if (m.type === "frame" && state.model) { onFrame(m); if (m.cobot && window.ergocapCobot) window.ergocapCobot.onFrame(m.cobot); }
      else if (m.type === "alert") onAlert(m.alert, false);
    };
  }

  // ---------------------------------------------------------------- live calibration
  let cal = null;
  function renderCal(st) {
    $("#calsteps").innerHTML = "";
    for (const s of st.steps) {
      const li = document.createElement("li");
      li.textContent = `${s.name.replace(/_/g, " ")} (${s.kind}, ${s.duration_s} s)` + (s.frames ? ` — ${s.frames} frames` : "");
      if (s.frames) li.className = "done";
      if (st.capturing === s.name) li.className = "cur";
      $("#calsteps").appendChild(li);
    }
    if (st.error) $("#calquality").innerHTML = `<p style="color:#d23c3c"></p>`, $("#calquality p").textContent = st.error;
    if (st.quality) {
      let h = `<table class="q"><tr><th>segment</th><th>method</th><th>static spread °</th><th>planarity</th><th>change °</th></tr>`;
      for (const [seg, q] of Object.entries(st.quality.segments)) {
        const pl = Object.entries(q.planarity).map(([k, v]) => `${k} ${v === null ? "–" : v.toFixed(3)}`).join(", ") || "–";
        h += `<tr><td>${seg}</td><td>${q.method}</td><td>${q.static_spread_deg === null ? "–" : q.static_spread_deg.toFixed(2)}</td><td>${pl}</td><td>${q.change_deg === null ? "–" : q.change_deg.toFixed(1)}</td></tr>`;
      }
      $("#calquality").innerHTML = h + "</table><p>Calibration in use.</p>";
    }
  }
  async function openCalibration(name) {
    cal = { worker: name, running: false };
    $("#calworker").textContent = name;
    $("#calinstr").textContent = "Press Start and follow the instructions.";
    $("#calcount").textContent = ""; $("#calquality").innerHTML = "";
    const r = await api(`/api/workers/${encodeURIComponent(name)}/calibration/start`, { method: "POST", body: "{}" });
    cal.status = r.body; renderCal(r.body);
    $("#caldlg").showModal();
  }
  const sleep = ms => new Promise(r => setTimeout(r, ms));
  async function countdown(sec, label) {
    for (let s = Math.ceil(sec); s > 0; s--) { $("#calcount").textContent = `${label} ${s}`; await sleep(1000); }
    $("#calcount").textContent = "";
  }
  async function runCalibration() {
    if (!cal || cal.running) return;
    cal.running = true; $("#calgo").disabled = true;
    const w = encodeURIComponent(cal.worker);
    try {
      for (const s of cal.status.steps) {
        $("#calinstr").textContent = s.instructions;
        await countdown(3, "get ready:");
        let r = await api(`/api/workers/${w}/calibration/capture/${s.name}`, { method: "POST" });
        renderCal(r.body);
        await countdown(s.duration_s, s.kind === "static" ? "hold still:" : "keep moving:");
        r = await api(`/api/workers/${w}/calibration/stop`, { method: "POST" });
        renderCal(r.body);
      }
      $("#calinstr").textContent = "Computing the calibration…";
      const r = await api(`/api/workers/${w}/calibration/finish`, { method: "POST" });
      renderCal(r.body);
      $("#calinstr").textContent = r.ok ? "Done." : "The calibration failed: repeat the steps.";
    } finally { cal.running = false; $("#calgo").disabled = false; }
  }
  $("#calgo").addEventListener("click", runCalibration);
  $("#calclose").addEventListener("click", () => $("#caldlg").close());

  connect();
})();
