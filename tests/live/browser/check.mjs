// Open the dashboard in Debian's headless Chromium and check what a worker would see:
// the page loads, the skeleton moves with the replayed data, a warning appears.
// Usage: node check.mjs URL OUT_DIR [CHROMIUM]   -> prints one JSON line of findings.
import { chromium } from "playwright-core";
import { mkdirSync } from "node:fs";

const [url, out, exe] = process.argv.slice(2);
mkdirSync(out, { recursive: true });
const executablePath = exe || process.env.CHROMIUM || "/usr/bin/chromium";
const browser = await chromium.launch({ executablePath, headless: true,
  args: ["--no-sandbox", "--disable-gpu", "--autoplay-policy=no-user-gesture-required"] });
const result = { ok: false, errors: [], requests: [] };
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 820 } });
  page.on("pageerror", e => result.errors.push(String(e)));
  page.on("console", m => { if (m.type() === "error") result.errors.push(m.text()); });
  page.on("request", r => result.requests.push(r.url()));
  const resp = await page.goto(url, { waitUntil: "load", timeout: 15000 });
  result.status = resp.status();
  result.title = await page.title();
  await page.waitForFunction(() => window.ergocap && window.ergocap.connected, null, { timeout: 15000 });
  await page.waitForSelector("article.worker canvas", { timeout: 15000 });
  await page.waitForFunction(() => Object.values(window.ergocap.workers).some(w => w.lastPositions), null, { timeout: 15000 });
  const snap = () => page.evaluate(() => {
    const w = Object.values(window.ergocap.workers)[0];
    return { positions: w.lastPositions, pixels: w.canvas.toDataURL(), updates: w.updates, workers: Object.keys(window.ergocap.workers) };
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
  result.updates = b.updates - a.updates;
  result.workers = b.workers;
  await page.waitForSelector("#alerts li", { timeout: 20000 });
  result.alert_text = await page.locator("#alerts li").first().innerText();
  result.banner_visible = await page.locator("#banner").isVisible();
  result.gauges = await page.locator(".gauge").count();
  result.scores = await page.locator(".score").allInnerTexts();
  result.beeps = await page.evaluate(() => window.ergocap.beeps);
  await page.screenshot({ path: `${out}/dashboard_alert.png` });
  result.ok = true;
} catch (e) {
  result.errors.push(String(e));
} finally {
  await browser.close();
}
console.log(JSON.stringify(result));
