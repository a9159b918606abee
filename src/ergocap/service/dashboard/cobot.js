// ergocap dashboard: the cobot panel (thesis Fig. 4, the RViz view). Draws the payload of
// ergocap.robot.dashboard.cobot_view: the robot's joint chain (grey) with the thesis's two
// segments (blue), the operator's right arm (red), the least-distance segment (yellow),
// and the fail-safe state. Plain JS and Canvas 2D; no request leaves the page.
// Use: window.ergocapCobot.onFrame(payload) for every frame that carries one.
"use strict";
(function () {
  const state = { el: null, canvas: null, view: { az: -2.2, el: 0.35 }, last: null, frames: 0 };

  // RCS: x forward of the robot, y left, z up. Orbit camera at az (about z), tilted by el.
  function project(p, W, H) {
    const v = state.view, ca = Math.cos(v.az), sa = Math.sin(v.az), ce = Math.cos(v.el), se = Math.sin(v.el);
    const x = p[0] - 0.35, y = p[1], z = p[2] - 0.35;  // look at the robot's workspace
    const x1 = x * ca - y * sa, y1 = x * sa + y * ca;
    const depth = x1 * ce + z * se, up = z * ce - x1 * se;
    const f = 2.4 / (3.0 - depth), s = H * 0.45 * f;
    return [W / 2 + y1 * s, H * 0.55 - up * s];
  }
  function panel() {
    if (state.el) return state;
    const el = document.createElement("section");
    el.id = "cobot";
    el.setAttribute("aria-label", "cobot");
    el.innerHTML = '<h2>Cobot</h2><canvas width="360" height="300"></canvas><div class="cobotinfo"></div>';
    (document.querySelector("main") || document.body).appendChild(el);
    state.el = el;
    state.canvas = el.querySelector("canvas");
    let down = null;
    state.canvas.addEventListener("pointerdown", e => { down = [e.clientX, e.clientY, state.view.az, state.view.el]; });
    state.canvas.addEventListener("pointermove", e => {
      if (!down) return;
      state.view.az = down[2] + (e.clientX - down[0]) * 0.01;
      state.view.el = Math.max(-1.2, Math.min(1.2, down[3] + (e.clientY - down[1]) * 0.01));
      if (state.last) draw(state.last);
    });
    state.canvas.addEventListener("pointerup", () => { down = null; });
    return state;
  }
  const ok = p => p && p[0] !== null && p[1] !== null && p[2] !== null;
  function line(ctx, pts, color, width, W, H) {
    const P = pts.filter(ok).map(p => project(p, W, H));
    if (P.length < 2) return;
    ctx.strokeStyle = color; ctx.lineWidth = width; ctx.beginPath();
    ctx.moveTo(P[0][0], P[0][1]);
    for (let i = 1; i < P.length; i++) ctx.lineTo(P[i][0], P[i][1]);
    ctx.stroke();
  }
  function draw(v, canvas) {
    const c = canvas || panel().canvas, ctx = c.getContext("2d"), W = c.width, H = c.height;
    ctx.fillStyle = "#0c1116"; ctx.fillRect(0, 0, W, H);
    ctx.lineCap = "round";
    for (let i = -2; i <= 4; i++) {  // floor grid of the robot base plane, 0.25 m
      line(ctx, [[i * 0.25, -0.75, 0], [i * 0.25, 1.0, 0]], "#1e2a35", 1, W, H);
      line(ctx, [[-0.5, i * 0.25 - 0.25, 0], [1.0, i * 0.25 - 0.25, 0]], "#1e2a35", 1, W, H);
    }
    line(ctx, v.robot_chain, "#8a96a3", 7, W, H);
    for (const [a, b] of v.robot_segments) line(ctx, [v.robot_chain[a], v.robot_chain[b]], "#4c8ed9", 3, W, H);
    line(ctx, v.arm, "#d23c3c", 5, W, H);
    const ld = v.least_distance;
    if (ld) line(ctx, [ld.robot_point, ld.human_point], "#f2d024", 3, W, H);
    const info = c.parentElement && c.parentElement.querySelector(".cobotinfo");
    if (info) {
      info.textContent = (ld ? `least distance ${ld.distance_m.toFixed(2)} m (${ld.robot_segment} / ${ld.human_segment}) · ` : "no arm · ")
        + `gain ${v.gain === null ? "–" : v.gain.toFixed(2)} N · ` + (v.tripped ? `⚠ avoidance off: ${v.reason}` : `α ${v.alpha.toFixed(2)}`);
    }
    return ctx;
  }
  function onFrame(v) {
    if (!v || v.format !== "ergocap.cobot_view/1") return;
    state.last = v; state.frames++;
    draw(v);
  }
  const api = { onFrame, draw, project, state };
  if (typeof window !== "undefined") window.ergocapCobot = api;
  if (typeof module !== "undefined") module.exports = api;
})();
