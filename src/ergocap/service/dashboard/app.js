// ergocap live dashboard: one panel per worker in a grid (3D skeleton, the running OCRA
// index, a traffic light per body region, a trend of the main angles and the index, joint
// gauges with their zones and the time in each, the main scores in words), warnings that
// clear, with sound. Plain JS and Canvas 2D, served by the service: the page loads
// nothing from the network.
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
  // Browsers keep audio suspended until the page gets a click: the header button says so
  // ("click to enable sound") instead of staying silent without a word.
  let audio = null;
  state.sound = { wanted: true, state: "off" };
  function audioState() {
    if (!state.sound.wanted) return "off";
    if (!audio) return "blocked";
    return audio.state === "running" ? "on" : "blocked";
  }
  function renderSound() {
    const st = audioState(), b = $("#sound");
    state.sound.state = st;
    b.dataset.state = st;
    b.textContent = st === "on" ? "♪ sound on" : st === "off" ? "sound off" : "♪ click to enable sound";
    b.title = st === "blocked" ? "The browser blocks sound until you click on the page" : "Warnings beep when raised";
  }
  function initAudio() {
    try {
      audio = audio || new (window.AudioContext || window.webkitAudioContext)();
      audio.onstatechange = renderSound;
    } catch (e) { audio = null; }
    renderSound();
  }
  function soundClick() {
    if (audioState() === "on") state.sound.wanted = false;
    else {
      state.sound.wanted = true;
      initAudio();
      if (audio && audio.state !== "running") audio.resume().then(renderSound, renderSound);
    }
    renderSound();
  }
  function beep(danger) {
    if (audioState() !== "on") return;
    try {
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

  // ---------------------------------------------------------------- words
  // Every key has a label from the service (/api/model "labels"); an unknown one is spelled
  // out, never shown raw.
  function words(k) { const s = String(k).replace(/[_:]+/g, " ").trim(); return s.charAt(0).toUpperCase() + s.slice(1); }
  function label(k) { const l = state.model && state.model.labels && state.model.labels[k]; return l ? l.label : words(k); }
  function unit(k) { const l = state.model && state.model.labels && state.model.labels[k]; return l ? l.unit : ""; }
  function fmt(k, v) {
    if (v === null || v === undefined || Number.isNaN(v)) return "–";
    const u = unit(k);
    if (u === "share" || u === "share of limit") return (100 * v).toFixed(0) + " %";
    if (u === "% of limit") return v.toFixed(0) + " % of limit";
    if (u === "s") return v.toFixed(1) + " s";
    if (u === "per min") return v.toFixed(0) + " /min";
    if (u === "score") return String(Math.round(v * 10) / 10);
    return String(Math.round(v * 100) / 100);
  }
  const BAND = ["green", "yellow", "red"];
  const LIGHT = { green: "#2e9d5b", yellow: "#d9b92a", red: "#d23c3c", "not measured": "#4b5560" };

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
  function zoneName(z, i) { return (z.names && z.names[i]) || (z.labels && z.labels[i]) || ""; }
  function buildGauge(z) {
    const [lo, hi] = gaugeRange(z);
    const el = document.createElement("div");
    el.className = "gauge"; el.dataset.angle = z.angle;
    const edges = [lo].concat(z.bounds_deg.filter(b => b > lo && b < hi)).concat([hi]);
    let segs = "";
    for (let i = 0; i < edges.length - 1; i++)
      segs += `<div class="seg" style="width:${(100 * (edges[i + 1] - edges[i]) / (hi - lo)).toFixed(2)}%;background:${zoneColour(z, zoneOf(z, (edges[i] + edges[i + 1]) / 2))}"></div>`;
    el.innerHTML = `<div class="lbl"><span class="gname"></span><b class="val">–</b></div>
      <div class="bar">${segs}<div class="needle" style="left:0"></div></div>
      <div class="zt" role="img"></div><div class="zlegend"></div>`;
    $(".gname", el).textContent = z.label || label(z.angle);
    $(".bar", el).title = `zones: ${z.names ? z.names.join(" · ") : z.bounds_deg.join(", ") + "°"}` + (z.source ? `\nsource: ${z.source}` : "");
    return el;
  }
  function updateGauge(el, z, deg, exp) {
    const [lo, hi] = gaugeRange(z);
    const val = $(".val", el), needle = $(".needle", el);
    if (deg === null || deg === undefined) { val.textContent = "no signal"; needle.style.display = "none"; }
    else {
      const v = z.absolute ? Math.abs(deg) : deg;
      val.textContent = deg.toFixed(0) + "°";
      needle.style.display = "";
      needle.style.left = (100 * (Math.max(lo, Math.min(hi, v)) - lo) / (hi - lo)).toFixed(1) + "%";
    }
    if (exp) {
      const tot = exp.time_s.reduce((a, b) => a + b, 0) + exp.uncovered_s;
      if (tot > 0) {
        // The bar of time in each zone, every segment labelled (percent inside when it fits)
        // and a legend in words below it.
        let h = "", legend = [];
        exp.time_s.forEach((t, i) => {
          const pct = 100 * t / tot;
          const name = zoneName(z, i);
          h += `<div class="zseg" style="width:${pct.toFixed(2)}%;background:${zoneColour(z, i)}" title="${name}: ${t.toFixed(1)} s (${pct.toFixed(0)} %)">${pct >= 14 ? pct.toFixed(0) + "%" : ""}</div>`;
          legend.push(`<span><i style="background:${zoneColour(z, i)}"></i>${name} ${pct.toFixed(0)} %</span>`);
        });
        if (exp.uncovered_s > 0) {
          const pct = 100 * exp.uncovered_s / tot;
          h += `<div class="zseg" style="width:${pct.toFixed(2)}%;background:#555" title="no signal: ${exp.uncovered_s.toFixed(1)} s">${pct >= 14 ? pct.toFixed(0) + "%" : ""}</div>`;
          legend.push(`<span><i style="background:#555"></i>no signal ${pct.toFixed(0)} %</span>`);
        }
        $(".zt", el).innerHTML = h;
        $(".zt", el).setAttribute("aria-label", "time in each zone: " + legend.map(x => x.replace(/<[^>]+>/g, "")).join(", "));
        $(".zlegend", el).innerHTML = `<small>time in zone:</small> ` + legend.join("");
      }
    }
  }

  // ---------------------------------------------------------------- trend
  // The last TREND_S seconds of the main angles (left axis, degrees) and the running OCRA
  // index (right axis), redrawn on every update.
  const TREND_S = 60;
  const TCOL = ["#f2a541", "#5aa9e6", "#8bd17c", "#e07be0", "#dfe6ec", "#ff6b6b", "#ffd166"];
  function trendSeries(names) {
    const side = names.some(n => n.startsWith("right_")) ? "right" : "left";
    const want = [`${side}_shoulder_flexion`, `${side}_shoulder_abduction`, `${side}_elbow_flexion`, `${side}_wrist_flexion`, "trunk_flexion"];
    return want.filter(n => names.indexOf(n) >= 0);
  }
  function pushTrend(wk, t, d) {
    if (t === undefined || !d.angles_deg) return;
    const names = state.model.angle_names;
    const row = { t, a: wk.trendNames.map(n => d.angles_deg[names.indexOf(n)]), idx: {} };
    for (const side of ["right", "left"]) {
      const v = (d.scores || {})["ocra_index:" + side];
      if (v !== undefined && v !== null) row.idx[side] = v;
    }
    const tr = wk.trend;
    if (tr.length && t < tr[tr.length - 1].t) tr.length = 0;  // the stream restarted (a replay loop)
    tr.push(row);
    while (tr.length && tr[0].t < t - TREND_S) tr.shift();
  }
  function drawTrend(wk) {
    const c = wk.trendCanvas, ctx = c.getContext("2d"), tr = wk.trend;
    // Drawn at the size it is shown (no stretched text), in CSS pixels.
    const dpr = window.devicePixelRatio || 1, cw = Math.round(c.clientWidth * dpr), chh = Math.round(c.clientHeight * dpr);
    if (cw > 0 && (c.width !== cw || c.height !== chh)) { c.width = cw; c.height = chh; }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const W = c.width / dpr, H = c.height / dpr;
    ctx.fillStyle = "#0c1116"; ctx.fillRect(0, 0, W, H);
    const L = 34, R = 52, T = 16, B = 16, pw = W - L - R, ph = H - T - B;
    ctx.font = "10px sans-serif"; ctx.fillStyle = "#8a96a3"; ctx.strokeStyle = "#1e2a35"; ctx.lineWidth = 1;
    const amin = -45, amax = 150;
    for (const v of [0, 45, 90, 135]) {
      const y = T + ph * (1 - (v - amin) / (amax - amin));
      ctx.beginPath(); ctx.moveTo(L, y); ctx.lineTo(L + pw, y); ctx.stroke(); ctx.fillText(v + "°", 4, y + 3);
    }
    if (!tr.length) { ctx.fillText("waiting for data", L + 6, T + 12); return; }
    const t1 = tr[tr.length - 1].t, t0 = t1 - TREND_S;
    const X = t => L + pw * (t - t0) / TREND_S;
    ctx.fillText(`last ${TREND_S} s`, L + pw - 40, H - 4);
    wk.trendNames.forEach((n, j) => {
      ctx.strokeStyle = TCOL[j % TCOL.length]; ctx.lineWidth = 1.4; ctx.beginPath();
      let pen = false;
      for (const r of tr) {
        const v = r.a[j];
        if (v === null || v === undefined) { pen = false; continue; }
        const y = T + ph * (1 - (Math.max(amin, Math.min(amax, v)) - amin) / (amax - amin));
        if (pen) ctx.lineTo(X(r.t), y); else ctx.moveTo(X(r.t), y);
        pen = true;
      }
      ctx.stroke();
    });
    // running index, right axis 0..max(6, highest seen), band bounds dotted
    const sides = ["right", "left"].filter(s => tr.some(r => r.idx[s] !== undefined));
    if (sides.length) {
      const imax = Math.max(6, ...tr.flatMap(r => Object.values(r.idx))) * 1.1;
      const Y = v => T + ph * (1 - v / imax);
      ctx.setLineDash([2, 3]);
      for (const [b, col] of [[2.2, LIGHT.yellow], [3.5, LIGHT.red]]) {
        ctx.strokeStyle = col; ctx.beginPath(); ctx.moveTo(L, Y(b)); ctx.lineTo(L + pw, Y(b)); ctx.stroke();
        ctx.fillStyle = col; ctx.fillText("OCRA " + b, L + pw + 2, Y(b) + 3);
      }
      ctx.setLineDash([]);
      sides.forEach((s, k) => {
        ctx.strokeStyle = k ? "#c9a0ff" : "#ffffff"; ctx.lineWidth = 2.2; ctx.beginPath();
        let pen = false;
        for (const r of tr) {
          const v = r.idx[s];
          if (v === undefined) { pen = false; continue; }
          if (pen) ctx.lineTo(X(r.t), Y(Math.min(v, imax))); else ctx.moveTo(X(r.t), Y(Math.min(v, imax)));
          pen = true;
        }
        ctx.stroke();
      });
    }
    // legend: what each line is, in words
    let x = L;
    ctx.font = "10px sans-serif";
    const items = wk.trendNames.map((n, j) => [label(n), TCOL[j % TCOL.length]]);
    sides.forEach((s, k) => items.push([`OCRA index, ${s} arm (right axis)`, k ? "#c9a0ff" : "#ffffff"]));
    for (const [txt, col] of items) {
      ctx.fillStyle = col; ctx.fillRect(x, 4, 10, 3); ctx.fillStyle = "#cfd6dd"; ctx.fillText(txt, x + 13, 10);
      x += ctx.measureText(txt).width + 24;
    }
  }

  // ---------------------------------------------------------------- lights and scores
  const SHOWN = ["rula", "rula_max", "reba", "reba_max", "rula_high_share", "reba_high_share"];
  const ARM = ["ocra_pom", "ocra_fom", "ocra_mvc_mean", "ocra_frequency", "mvc_pct"];
  function renderOcra(wk, d) {
    if (d.ocra) wk.ocra = d.ocra;  // sent about once a second: keep the last one
    const oc = wk.ocra || {}, idx = oc.index || {};
    let h = "";
    const sides = Object.keys(idx);
    for (const side of sides) {
      const v = idx[side], band = v.risk_band;
      h += `<div class="ocra" data-side="${side}" data-band="${band}"><span class="olbl">${label("ocra_index:" + side)}</span>
        <b class="oval" style="color:${LIGHT[band] || "#fff"}">${v.ocra_index.toFixed(1)}</b><span class="chip" style="background:${LIGHT[band] || "#555"}">${band}</span></div>`;
    }
    if (!sides.length) {
      h = `<div class="ocra none">${state.model.task ? "OCRA index: " + (oc.index_error ? oc.index_error : "waiting for data")
        : "OCRA index: start the service with a task file (--task) to compute it"}</div>`;
    }
    $(".ocras", wk.el).innerHTML = h;
    const regions = oc.regions || {};
    const keys = Object.keys(regions).filter(k => regions[k].level !== null || !/^left_/.test(k) || Object.keys(regions).some(x => /^left_/.test(x) && regions[x].level !== null));
    $(".lights", wk.el).innerHTML = keys.map(k => {
      const r = regions[k];
      return `<div class="light" data-region="${k}" data-light="${r.light}" title="${r.why}"><i style="background:${LIGHT[r.light]}"></i><span>${r.label}</span><small>${r.light}</small></div>`;
    }).join("") || `<div class="light none">body regions: waiting for data</div>`;
  }
  // Near a joint's gimbal lock (its middle angle within the margin of ±90°: the shoulder
  // abducted to the horizontal) the decomposition's flexion and rotation are not robust. The
  // gauges show what the scorers read there (ergocap.kinematics.conditioning.ScoringAngles):
  // the flexion gauge the segment's elevation acos(cos f · cos m), both flagged, and the
  // worker's panel says so while it lasts.
  function scoringAngles(deg) {
    const gl = state.model.gimbal_lock || { joints: [] }, names = state.model.angle_names;
    const out = { deg: deg.slice(), flagged: {}, notes: [] };
    for (const j of gl.joints) {
      const m = deg[names.indexOf(j.middle)];
      if (m === null || m === undefined || Math.abs(m) <= 90 - gl.margin_deg) continue;
      const why = `${label(j.middle)} ${m.toFixed(0)}°, within ${gl.margin_deg}° of ±90°: the gimbal lock of the joint's decomposition`;
      if (j.elevation) {
        const i = names.indexOf(j.elevation), f = deg[i];
        if (f !== null && f !== undefined) {
          const r = Math.PI / 180;
          out.deg[i] = Math.acos(Math.max(-1, Math.min(1, Math.cos(f * r) * Math.cos(m * r)))) / r;
        }
      }
      for (const o of j.outer) out.flagged[o] = why + (o === j.elevation ? "; shown and scored as the elevation" : "; not a robust reading");
      const pre = words(j.joint).toLowerCase() + " ", dof = n => label(n).toLowerCase().replace(pre, "");
      out.notes.push(`${j.joint}: ${dof(j.middle)} within ${gl.margin_deg}° of ±90° (gimbal lock): ${j.outer.map(dof).join(" and ")} are not robust there`
        + (j.elevation ? `; ${dof(j.elevation)} is shown and scored as the segment's elevation` : ""));
    }
    return out;
  }
  // What the heading method could not correct (sensor, time span, reason): those sensors'
  // angles are gaps, and the worker's panel says why rather than leaving them blank.
  function renderSensorWarnings(wk, d, extra) {
    const items = (d.heading_warnings || []).concat(extra || []);
    if (d.heading_error) items.unshift("heading: " + d.heading_error);
    const key = items.join("\n");
    if (key === wk.sensorWarnings) return;
    wk.sensorWarnings = key;
    const ul = $(".swarn", wk.el);
    ul.innerHTML = "";
    for (const t of items) {
      const i = t.indexOf(": ");
      const li = document.createElement("li");
      const b = document.createElement("b"), sp = document.createElement("span");
      b.textContent = i > 0 ? words(t.slice(0, i)) : "Sensor";
      sp.textContent = i > 0 ? t.slice(i + 2) : t;
      li.append("⚠ ", b, ": ", sp);
      ul.appendChild(li);
    }
  }
  function renderScores(wk, d) {
    const sc = d.scores || {};
    const sides = ["right", "left"].filter(s => Object.keys(sc).some(k => k.endsWith(":" + s)));
    const keys = SHOWN.filter(k => k in sc).concat(...sides.map(s => ARM.map(k => k + ":" + s).filter(k => k in sc)));
    if ("cycle_period_s" in sc) keys.push("cycle_period_s");
    $(".scores", wk.el).innerHTML = keys.map(k =>
      `<span class="score" data-score="${k}"><span class="slbl">${label(k)}</span> <b>${fmt(k, sc[k])}</b></span>`).join("");
  }

  // ---------------------------------------------------------------- workers
  function workerCard(name) {
    const el = document.createElement("article");
    el.className = "worker"; el.dataset.worker = name;
    el.innerHTML = `<div class="whead"><span class="name"></span><span class="meta"></span><button class="cal">Calibrate</button></div>
      <div class="wtop"><canvas class="skel" width="180" height="230"></canvas>
        <div class="wright"><div class="ocras"></div><h3>Body regions</h3><div class="lights"></div><div class="wal" aria-live="polite"></div><ul class="swarn"></ul></div></div>
      <h3>Trend</h3><canvas class="trend" width="560" height="120"></canvas>
      <h3>Joint angles and time in each zone</h3><div class="gauges"></div>
      <div class="scores"></div>`;
    $(".name", el).textContent = name;
    const wk = { name, el, canvas: $("canvas.skel", el), trendCanvas: $("canvas.trend", el), view: { az: 0.5, el: 0.15 },
                 positions: null, floor: -1.0, gauges: {}, calibrated: false, updates: 0, trend: [],
                 trendNames: trendSeries(state.model.angle_names) };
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
    const active = [];
    for (const name of names) {
      const d = msg.workers[name];
      const wk = state.workers[name] || workerCard(name);
      wk.calibrated = d.calibrated;
      wk.updates++;
      const cov = d.coverage === null ? "–" : (100 * d.coverage).toFixed(1) + " %";
      $(".meta", wk.el).textContent = `${d.calibrated ? "" : "not calibrated · "}${d.frames} frames · lost ${d.lost} · coverage ${cov}` + (d.t !== undefined ? ` · t ${d.t.toFixed(1)} s` : "");
      if (d.positions) {
        wk.positions = d.positions;
        let zmin = 0; for (const p of d.positions) if (p && p[2] !== null && p[2] < zmin) zmin = p[2];
        wk.floor = Math.min(wk.floor, zmin);
        wk.lastPositions = d.positions;
      }
      drawSkeleton(wk);
      let lockNotes = [];
      if (d.angles_deg) {
        const shown = scoringAngles(d.angles_deg);
        lockNotes = shown.notes;
        state.model.zones.forEach(z => {
          const i = state.model.angle_names.indexOf(z.angle);
          updateGauge(wk.gauges[z.angle], z, shown.deg[i], d.exposure ? d.exposure[z.angle] : null);
          const g = wk.gauges[z.angle];
          const why = shown.flagged[z.angle];
          g.classList.toggle("lock", !!why);
          if (why) g.title = why; else g.removeAttribute("title");
        });
      }
      pushTrend(wk, d.t, d);
      drawTrend(wk);
      renderOcra(wk, d);
      renderScores(wk, d);
      renderSensorWarnings(wk, d, lockNotes);
      const act = d.active_alerts || [];
      wk.el.classList.toggle("alerting", act.length > 0);
      $(".wal", wk.el).textContent = act.length ? "⚠ " + act.map(a => a.message).join(" · ") : "";
      for (const a of act) active.push(Object.assign({ worker: name }, a));
    }
    state.active = active;
    renderBanner();
  }

  // ---------------------------------------------------------------- warnings
  // One line per warning episode (raise → changes of band → clear), updated in place; an
  // alert received twice (history and live) is shown once. The banner shows what is
  // active now, most severe first, and goes when nothing is.
  state.seen = new Set();
  state.episodes = {};
  state.active = [];
  const SEV = { danger: 2, warning: 1, info: 0 };
  function renderBanner() {
    const b = $("#banner"), act = state.active.slice().sort((x, y) => (SEV[y.severity] || 0) - (SEV[x.severity] || 0));
    if (!act.length) { b.classList.add("hidden"); b.textContent = ""; b.dataset.count = "0"; return; }
    b.classList.remove("hidden");
    b.classList.toggle("danger", act[0].severity === "danger");
    b.dataset.count = String(act.length);
    b.textContent = `⚠ ${act[0].worker}: ${act[0].message}` + (act.length > 1 ? `  (+${act.length - 1} more)` : "");
  }
  function onAlert(a, fromHistory) {
    const id = a.id || `${a.worker}/${a.rule}/${a.state}/${a.sample_time_s}`;
    if (state.seen.has(id)) return;  // already shown (history and live overlap)
    state.seen.add(id);
    state.alerts.push(a);
    const key = `${a.worker}/${a.episode || a.rule + "/" + a.since_s}`;
    let li = state.episodes[key];
    if (!li) {
      li = document.createElement("li");
      li.innerHTML = `<b></b> <span></span><br><small></small>`;
      li.dataset.rule = a.rule; li.dataset.worker = a.worker;
      state.episodes[key] = li;
      $("#alerts").prepend(li);
    }
    const cleared = a.state === "cleared";
    li.className = (cleared ? "cleared " : "active ") + (cleared ? (li.dataset.severity || "warning") : (a.severity || "warning"));
    if (!cleared) li.dataset.severity = a.severity || "warning";
    li.dataset.state = a.state;
    li.querySelector("b").textContent = `${a.worker} · ${cleared ? "✓ cleared" : "⚠"} ${a.label || words(a.rule)}`;
    if (!cleared) li.querySelector("span").textContent = a.message;
    const when = a.sample_time_s !== null && a.sample_time_s !== undefined ? a.sample_time_s.toFixed(1) + " s" : "";
    const since = a.since_s !== null && a.since_s !== undefined ? a.since_s.toFixed(1) + " s" : "";
    li.querySelector("small").textContent = cleared ? `from t ${since} to ${when}` : `since t ${since}` + (a.band ? ` · ${a.band} band` : "");
    while ($("#alerts").children.length > 200) $("#alerts").lastChild.remove();
    if (a.state === "raised" && !fromHistory) {
      if (!state.active.some(x => x.worker === a.worker && x.episode === a.episode))
        state.active.push({ worker: a.worker, rule: a.rule, episode: a.episode, severity: a.severity, message: a.message });
      else state.active = state.active.map(x => (x.worker === a.worker && x.episode === a.episode) ? Object.assign(x, { severity: a.severity, message: a.message }) : x);
      renderBanner();
      beep(a.severity === "danger");
    } else if (cleared && !fromHistory) {
      state.active = state.active.filter(x => !(x.worker === a.worker && x.episode === a.episode));
      renderBanner();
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
        (m.alerts || []).forEach(a => onAlert(a, true));  // shown once each, whatever the reconnects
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
  $("#sound").addEventListener("click", soundClick);
  // Any click on the page lets the browser start the audio (the button then says "sound on").
  document.addEventListener("pointerdown", e => {
    if (e.target.id !== "sound" && state.sound.wanted && audio && audio.state !== "running") audio.resume().then(renderSound, renderSound);
  });
  initAudio();
  $("#calclose").addEventListener("click", () => $("#caldlg").close());

  connect();
})();
