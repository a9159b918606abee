// Open the dashboard in Debian's headless Chromium and check what a worker and an
// ergonomist would see: the page loads, the skeleton moves with the replayed data, the
// running OCRA index and the body-region lights appear, every label is in words, the
// time-in-zone bars are labelled, the trend scrolls, warnings are raised once and clear,
// the banner follows them, and sound says it is blocked until a click.
// Usage: node check.mjs URL OUT_DIR [CHROMIUM] [MODE]   -> prints one JSON line of findings.
//   MODE "single" (default): the replayed worker; "grid": several workers, one panel each;
//   "heading": a worker whose heading stage reports sensors it cannot correct;
//   "gimbal": a worker whose shoulder passes its decomposition's gimbal lock.
import { chromium } from "playwright-core";
import { mkdirSync } from "node:fs";

const [url, out, exe, mode = "single"] = process.argv.slice(2);
mkdirSync(out, { recursive: true });
const executablePath = exe || process.env.CHROMIUM || "/usr/bin/chromium";
// The browser's default autoplay policy: sound is blocked until the page gets a click.
const browser = await chromium.launch({ executablePath, headless: true, args: ["--no-sandbox", "--disable-gpu"] });
const result = { ok: false, errors: [], requests: [] };
// An internal key: snake_case or key:side (what the issue found on the page).
const KEY = /[a-z]+_[a-z_]+|[a-z_]+:[a-z_]+/;
try {
  const page = await browser.newPage({ viewport: mode === "grid" ? { width: 1600, height: 1000 } : { width: 1400, height: 1000 } });
  page.on("pageerror", e => result.errors.push(String(e)));
  page.on("console", m => { if (m.type() === "error") result.errors.push(m.text()); });
  page.on("request", r => result.requests.push(r.url()));
  const resp = await page.goto(url, { waitUntil: "load", timeout: 15000 });
  result.status = resp.status();
  result.title = await page.title();
  await page.waitForFunction(() => window.ergocap && window.ergocap.connected, null, { timeout: 15000 });
  await page.waitForSelector("article.worker canvas", { timeout: 15000 });
  if (mode === "heading") {
    // a take whose forearm and hand sensors the heading stage cannot correct: the panel says so
    await page.waitForSelector("article.worker .swarn li", { timeout: 40000 });
    await page.waitForTimeout(1500);
    result.sensor_warnings = await page.locator("article.worker .swarn li").allInnerTexts();
    await page.screenshot({ path: `${out}/dashboard_heading.png` });
    result.ok = true;
  } else if (mode === "gimbal") {
    // a shoulder-abduction take: near 90° of abduction the gauges flag flexion and rotation
    await page.waitForSelector("article.worker .gauge.lock", { timeout: 40000 });
    // one read of the page (gauges and panel of the same frame): the lock comes and goes with each abduction
    Object.assign(result, await page.evaluate(() => ({
      lock_gauges: [...document.querySelectorAll("article.worker .gauge.lock")].map(e => [e.dataset.angle, e.title, e.querySelector(".val").textContent]),
      sensor_warnings: [...document.querySelectorAll("article.worker .swarn li")].map(e => e.innerText) })));
    await page.screenshot({ path: `${out}/dashboard_gimbal.png` });
    result.ok = true;
  } else if (mode === "grid") {
    await page.waitForFunction(() => document.querySelectorAll("article.worker").length >= 3, null, { timeout: 20000 });
    await page.waitForFunction(() => document.querySelectorAll(".light[data-light='green'], .light[data-light='yellow'], .light[data-light='red']").length >= 6, null, { timeout: 30000 });
    await page.waitForTimeout(1500);
    result.boxes = await page.locator("article.worker").evaluateAll(els => els.map(e => { const r = e.getBoundingClientRect(); return [r.x, r.y, r.width, r.height]; }));
    result.workers = await page.evaluate(() => Object.keys(window.ergocap.workers).sort());
    result.lights = await page.locator("article.worker").first().locator(".light").evaluateAll(els => els.map(e => [e.dataset.region, e.dataset.light, e.innerText]));
    await page.screenshot({ path: `${out}/dashboard_grid.png`, fullPage: false });
    result.ok = true;
  } else {
    await page.waitForFunction(() => Object.values(window.ergocap.workers).some(w => w.lastPositions), null, { timeout: 15000 });
    result.sound_before = await page.locator("#sound").innerText();
    result.sound_state_before = await page.locator("#sound").getAttribute("data-state");
    const snap = () => page.evaluate(() => {
      const w = Object.values(window.ergocap.workers)[0];
      return { positions: w.lastPositions, pixels: w.canvas.toDataURL(), trend: w.trendCanvas.toDataURL(), updates: w.updates,
               workers: Object.keys(window.ergocap.workers) };
    });
    const a = await snap();
    await page.screenshot({ path: `${out}/dashboard_1.png` });
    await page.waitForTimeout(1200);
    const b = await snap();
    let moved = 0;
    a.positions.forEach((p, i) => { const q = b.positions[i]; if (p && q && p[0] !== null && q[0] !== null)
      moved = Math.max(moved, Math.hypot(p[0] - q[0], p[1] - q[1], p[2] - q[2])); });
    result.skeleton_moved_m = moved;
    result.canvas_changed = a.pixels !== b.pixels;
    result.trend_changed = a.trend !== b.trend;
    result.updates = b.updates - a.updates;
    result.workers = b.workers;
    // sound: a click enables it, and the button says so
    await page.locator("#sound").click();
    await page.waitForFunction(() => document.querySelector("#sound").dataset.state === "on", null, { timeout: 5000 }).catch(() => {});
    result.sound_after = await page.locator("#sound").innerText();
    result.sound_state_after = await page.locator("#sound").getAttribute("data-state");
    // the running index and the lights
    await page.waitForSelector(".ocra[data-side='right']", { timeout: 30000 });
    // The running exposure starts on the trial's first seconds (arm at rest) and converges to
    // the whole take's: the elbow light reaches the batch report's red once enough of the take
    // has streamed (the test asserts it; waiting here keeps the test from racing the replay).
    await page.waitForFunction(() => document.querySelector(".light[data-region='right_elbow'][data-light='red']"),
                               null, { timeout: 40000 }).catch(() => {});
    result.index_text = await page.locator(".ocra[data-side='right']").innerText();
    result.lights = await page.locator(".light").evaluateAll(els => els.map(e => [e.dataset.region, e.dataset.light]));
    // warnings: raised, then a clear; the banner follows what is active
    await page.waitForSelector("#alerts li", { timeout: 20000 });
    result.banner_visible_on_raise = await page.locator("#banner").isVisible();
    await page.screenshot({ path: `${out}/dashboard_alert.png` });
    await page.waitForSelector("#alerts li[data-state='cleared']", { timeout: 30000 });
    const beeps0 = await page.evaluate(() => window.ergocap.beeps);
    await page.waitForTimeout(6000);  // more raises and clears; a beep for each raise now that sound is on
    result.beeps = (await page.evaluate(() => window.ergocap.beeps)) - beeps0;
    result.page = await page.evaluate(() => {
      const st = window.ergocap;
      const lis = [...document.querySelectorAll("#alerts li")];
      const ids = st.alerts.map(a => a.id);
      const episodes = new Set(st.alerts.map(a => `${a.worker}/${a.episode}`));
      const banner = document.querySelector("#banner");
      // a warning cleared and not raised again: its message must not be on the banner
      const last = {};
      for (const a of st.alerts) last[`${a.worker}/${a.rule}`] = a;
      const stale = Object.values(last).filter(a => a.state === "cleared" && banner.textContent.includes(a.message || "\u0000"));
      return {
        li: lis.length, episodes: episodes.size, ids: ids.length, unique_ids: new Set(ids).size,
        cleared_li: lis.filter(l => l.dataset.state === "cleared").length,
        first_cleared: (lis.find(l => l.dataset.state === "cleared") || {}).innerText || "",
        raised_ids: st.alerts.filter(a => a.state === "raised").length,
        banner_visible: !banner.classList.contains("hidden"), banner_count: Number(banner.dataset.count || 0),
        active: st.active.length, stale_on_banner: stale.map(a => a.rule),
      };
    });
    // every label a person reads: words, no internal keys
    const texts = await page.evaluate(() => [...document.querySelectorAll(
      ".gname, .slbl, .light span, .olbl, #alerts li b, #alerts li span, .zlegend, .wal, #banner")].map(e => e.innerText));
    result.labels = texts.slice(0, 40);
    result.raw_keys = texts.filter(t => /[a-z]+_[a-z_]+|[a-z_]+:[a-z_]+/.test(t));
    result.zone_legends = await page.locator(".zlegend").allInnerTexts();
    result.gauges = await page.locator(".gauge").count();
    result.scores = await page.locator(".score").allInnerTexts();
    // Raises counted by the service against raises on the page, without racing the replay:
    // the service's count before (every one of them must reach the page), the page's, and the
    // service's after (the page cannot show more than were raised).
    const raisedOnService = async () => page.evaluate(async () => {
      const r = await fetch("/metrics", { headers: { Authorization: "Bearer " + window.ERGOCAP_TOKEN } });
      const line = (await r.text()).split("\n").find(l => l.startsWith('ergocap_alerts_total{state="raised"}'));
      return Number(line.trim().split(/\s+/).pop());
    });
    const before = await raisedOnService();
    await page.waitForFunction(n => window.ergocap.alerts.filter(a => a.state === "raised").length >= n,
                               before, { timeout: 5000 }).catch(() => {});
    const onPage = await page.evaluate(() => window.ergocap.alerts.filter(a => a.state === "raised").length);
    const after = await raisedOnService();
    result.raised = { before, on_page: onPage, after };
    await page.screenshot({ path: `${out}/dashboard_cleared.png` });
    result.ok = true;
  }
} catch (e) {
  result.errors.push(String(e));
} finally {
  await browser.close();
}
console.log(JSON.stringify(result));
